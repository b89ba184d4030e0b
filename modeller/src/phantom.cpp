#include "vasculab/modeller/phantom.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <limits>
#include <mutex>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <system_error>
#include <thread>
#include <utility>

#include "vasculab/common/atomic_file.h"
#include "vasculab/common/error.h"
#include "vasculab/common/progress.h"
#include "vasculab/modeller/image_io.h"
#include "vasculab/modeller/mesh_io.h"

namespace vasculab {
namespace {

using Json = nlohmann::ordered_json;

constexpr double kPi = 3.14159265358979323846;
constexpr double kInf = std::numeric_limits<double>::infinity();

// ---------------------------------------------------------------------------------------------
// anatomy as authored: fixed physical LPS mm (x patient left, y posterior, z superior), with the
// body centre at the origin; the grid is centred on it.

/// tissue values, HU
struct Hu {
  double air = -1000.0;
  double fat = -100.0;
  double soft_tissue = 40.0;
  double vertebra = 700.0;
  double lumen = 350.0;
};

/// an ellipse in the axial (x, y) plane, extruded along z: centre and semi-axes, mm
struct AxialEllipse {
  double cx = 0.0, cy = 0.0;
  double ax = 1.0, ay = 1.0;
};

/// a vessel: a centripetal Catmull-Rom curve through control points with a radius per control
/// point (smoothstep in arc length between them). A branch starts on its parent's centreline,
/// at the parent node nearest `junction_hint`; that node is prepended to `points`.
struct VesselSpec {
  std::string name;
  int parent = -1;                       // index into Anatomy::vessels, -1 for the root
  Vec3 junction_hint{0.0, 0.0, 0.0};     // LPS mm
  std::vector<Vec3> points;              // LPS mm, after the junction for a branch
  std::vector<double> radii;             // mm, one per control point (junction included)
  std::vector<std::string> piece_names;  // root: names of its runs between junctions
};

enum class Where { Start, End, BackFromEnd, Ostium };

struct LandmarkSpec {
  std::string name;
  int vessel = 0;
  Where where = Where::Start;
  double back_mm = 0.0;  // BackFromEnd: arc length back from the distal end
};

struct Anatomy {
  std::string name;
  AxialEllipse body_outer;  // skin: fat inside
  AxialEllipse body_inner;  // soft tissue inside
  AxialEllipse vertebra;    // bone column behind the aorta
  std::vector<VesselSpec> vessels;
  std::vector<LandmarkSpec> landmarks;
};

constexpr double kTargetBackMm = 5.0;  // targets sit this far back from a branch's end

Anatomy aorto_iliac_anatomy() {
  Anatomy a;
  a.name = "aorto-iliac";
  a.body_outer = {0.0, 0.0, 88.0, 70.0};
  a.body_inner = {0.0, 0.0, 76.0, 58.0};
  a.vertebra = {0.0, 32.0, 20.0, 16.0};
  // 0: abdominal aorta from the hiatus to the bifurcation, slightly left of the midline
  a.vessels.push_back({"aorta", -1, Vec3::Zero(),
                       {{8, 1, 136}, {9, 2, 105}, {8, 3, 70}, {5, 4, 30}, {3, 3, -8}},
                       {10.0, 9.6, 9.0, 8.4, 8.0},
                       {}});
  // 1: coeliac trunk, anterior
  a.vessels.push_back({"coeliac", 0, {9, 2, 120},
                       {{9, -12, 118}, {7, -24, 119}, {3, -34, 122}},
                       {3.5, 3.4, 3.2, 3.0},
                       {}});
  // 2: superior mesenteric, anterior then caudal in front of the aorta
  a.vessels.push_back({"sma", 0, {9, 2, 105},
                       {{9, -12, 101}, {8, -22, 90}, {6, -27, 72}, {4, -29, 55}},
                       {3.8, 3.6, 3.4, 3.2, 3.0},
                       {}});
  // 3: right renal (patient right = -x), crossing in front of the vertebra
  a.vessels.push_back({"right_renal", 0, {8, 2, 91},
                       {{-4, 4, 90}, {-22, 8, 88}, {-40, 12, 85}, {-52, 16, 83}},
                       {3.2, 3.1, 3.0, 2.9, 2.8},
                       {}});
  // 4: left renal
  a.vessels.push_back({"left_renal", 0, {8, 3, 87},
                       {{22, 4, 86}, {38, 9, 83}, {52, 14, 80}, {60, 18, 78}},
                       {3.2, 3.1, 3.0, 2.9, 2.8},
                       {}});
  // 5, 6: common iliacs, continued to the femoral access points
  a.vessels.push_back({"left_common_iliac", 0, {3, 3, -8},
                       {{14, 2, -28}, {30, 0, -58}, {45, -4, -90}, {54, -9, -118}, {57, -12, -141}},
                       {5.6, 5.3, 5.0, 4.8, 4.6, 4.5},
                       {}});
  a.vessels.push_back({"right_common_iliac", 0, {3, 3, -8},
                       {{-8, 2, -28}, {-24, 0, -58}, {-39, -4, -90}, {-48, -9, -118}, {-51, -12, -141}},
                       {5.6, 5.3, 5.0, 4.8, 4.6, 4.5},
                       {}});
  a.landmarks = {
      {"aortic_inlet", 0, Where::Start},
      {"aortic_bifurcation", 0, Where::End},
      {"right_femoral_access", 6, Where::End},
      {"left_femoral_access", 5, Where::End},
      {"coeliac_ostium", 1, Where::Ostium},
      {"coeliac_target", 1, Where::BackFromEnd, kTargetBackMm},
      {"sma_ostium", 2, Where::Ostium},
      {"sma_target", 2, Where::BackFromEnd, kTargetBackMm},
      {"right_renal_ostium", 3, Where::Ostium},
      {"right_renal_target", 3, Where::BackFromEnd, kTargetBackMm},
      {"left_renal_ostium", 4, Where::Ostium},
      {"left_renal_target", 4, Where::BackFromEnd, kTargetBackMm},
  };
  return a;
}

Anatomy arch_anatomy() {
  Anatomy a;
  a.name = "arch";
  a.body_outer = {0.0, 0.0, 94.0, 84.0};
  a.body_inner = {0.0, 0.0, 86.0, 76.0};
  a.vertebra = {-2.0, 54.0, 20.0, 16.0};
  // 0: aorta from the root through the arch to the distal descending aorta
  a.vessels.push_back({"aorta", -1, Vec3::Zero(),
                       {{-2, -30, -38}, {-9, -33, -5}, {-12, -28, 30}, {-8, -14, 58}, {3, 2, 70},
                        {14, 16, 62}, {20, 26, 40}, {21, 30, 5}, {19, 30, -50}, {16, 28, -100},
                        {14, 27, -128}},
                       {14.5, 14.5, 14.0, 13.0, 12.5, 12.0, 11.5, 11.0, 11.0, 10.5, 10.5},
                       {"ascending_aorta", "aortic_arch", "aortic_arch", "descending_aorta"}});
  a.vessels.push_back({"brachiocephalic", 0, {-6, -12, 75},
                       {{-12, -14, 92}, {-20, -15, 112}, {-26, -13, 132}},
                       {6.8, 6.2, 5.6, 5.2},
                       {}});
  a.vessels.push_back({"left_common_carotid", 0, {4, 0, 80},
                       {{6, -3, 100}, {9, -5, 120}, {11, -6, 138}},
                       {4.2, 4.0, 3.9, 3.8},
                       {}});
  a.vessels.push_back({"left_subclavian", 0, {14, 12, 72},
                       {{20, 13, 90}, {30, 14, 108}, {44, 16, 120}, {58, 18, 124}},
                       {4.8, 4.6, 4.5, 4.4, 4.3},
                       {}});
  a.landmarks = {
      {"aortic_root", 0, Where::Start},
      {"aortic_inlet", 0, Where::End},
      {"brachiocephalic_ostium", 1, Where::Ostium},
      {"brachiocephalic_target", 1, Where::BackFromEnd, kTargetBackMm},
      {"left_common_carotid_ostium", 2, Where::Ostium},
      {"left_common_carotid_target", 2, Where::BackFromEnd, kTargetBackMm},
      {"left_subclavian_ostium", 3, Where::Ostium},
      {"left_subclavian_target", 3, Where::BackFromEnd, kTargetBackMm},
  };
  return a;
}

// ---------------------------------------------------------------------------------------------
// tubes: sampled curves and round cones

constexpr double kSampleStepMm = 1.0;  // centreline nodes and tube samples, ~1 mm apart
constexpr int kDensePerSpan = 400;     // dense curve evaluations per control span

/// a vessel sampled into its tube: one sample per centreline node
struct Vessel {
  std::vector<Vec3> axis;         // LPS mm, proximal to distal
  std::vector<double> radius;     // tube radius at each sample, mm
  std::vector<Vec3> controls;     // control points used (junction prepended for a branch)
  double length_mm = 0.0;         // length of the sampled polyline
  int parent = -1;
  int parent_sample = -1;         // parent sample the branch starts at
};

Vec3 catmull_rom(const Vec3& p0, const Vec3& p1, const Vec3& p2, const Vec3& p3, double f) {
  // centripetal parameterisation (alpha 0.5): no cusps or self-intersections within a span
  const double t0 = 0.0;
  const double t1 = t0 + std::sqrt((p1 - p0).norm());
  const double t2 = t1 + std::sqrt((p2 - p1).norm());
  const double t3 = t2 + std::sqrt((p3 - p2).norm());
  const double t = t1 + f * (t2 - t1);
  const Vec3 a1 = ((t1 - t) * p0 + (t - t0) * p1) / (t1 - t0);
  const Vec3 a2 = ((t2 - t) * p1 + (t - t1) * p2) / (t2 - t1);
  const Vec3 a3 = ((t3 - t) * p2 + (t - t2) * p3) / (t3 - t2);
  const Vec3 b1 = ((t2 - t) * a1 + (t - t0) * a2) / (t2 - t0);
  const Vec3 b2 = ((t3 - t) * a2 + (t - t1) * a3) / (t3 - t1);
  return ((t2 - t) * b1 + (t - t1) * b2) / (t2 - t1);
}

double smoothstep_between(double s0, double s1, double r0, double r1, double s) {
  if (s1 <= s0) return r1;
  const double t = std::clamp((s - s0) / (s1 - s0), 0.0, 1.0);
  return r0 + (r1 - r0) * t * t * (3.0 - 2.0 * t);
}

/// samples the curve through `controls` every ~kSampleStepMm with radii from `radii`
void sample_vessel(const std::vector<Vec3>& controls, const std::vector<double>& radii, Vessel& v) {
  VASCULAB_DEMAND(controls.size() >= 2 && radii.size() == controls.size(), "bad vessel spec");
  const size_t n = controls.size();
  std::vector<Vec3> ext;
  ext.reserve(n + 2);
  ext.push_back(2.0 * controls[0] - controls[1]);
  ext.insert(ext.end(), controls.begin(), controls.end());
  ext.push_back(2.0 * controls[n - 1] - controls[n - 2]);
  for (size_t i = 1; i < ext.size(); ++i)
    VASCULAB_DEMAND((ext[i] - ext[i - 1]).norm() > 1e-6, "coincident control points");

  // dense curve and its arc length; control point c sits at dense index c * kDensePerSpan
  std::vector<Vec3> dense;
  dense.reserve((n - 1) * kDensePerSpan + 1);
  for (size_t span = 0; span + 1 < n; ++span)
    for (int q = 0; q < kDensePerSpan; ++q)
      dense.push_back(catmull_rom(ext[span], ext[span + 1], ext[span + 2], ext[span + 3],
                                  static_cast<double>(q) / kDensePerSpan));
  dense.push_back(controls[n - 1]);
  std::vector<double> cum(dense.size(), 0.0);
  for (size_t i = 1; i < dense.size(); ++i) cum[i] = cum[i - 1] + (dense[i] - dense[i - 1]).norm();
  std::vector<double> control_s(n);
  for (size_t c = 0; c < n; ++c) control_s[c] = cum[c * kDensePerSpan];

  const double length = cum.back();
  const int intervals = std::max(2, static_cast<int>(std::lround(length / kSampleStepMm)));
  v.axis.clear();
  v.radius.clear();
  size_t d = 0;
  for (int k = 0; k <= intervals; ++k) {
    const double s = length * k / intervals;
    while (d + 2 < dense.size() && cum[d + 1] < s) ++d;
    const double seg = cum[d + 1] - cum[d];
    const double f = seg > 0.0 ? std::clamp((s - cum[d]) / seg, 0.0, 1.0) : 0.0;
    v.axis.push_back(dense[d] + f * (dense[d + 1] - dense[d]));
    size_t c = 0;
    while (c + 2 < n && control_s[c + 1] < s) ++c;
    v.radius.push_back(smoothstep_between(control_s[c], control_s[c + 1], radii[c], radii[c + 1], s));
  }
  v.axis.front() = controls.front();
  v.axis.back() = controls.back();
  v.controls = controls;
  v.length_mm = 0.0;
  for (size_t i = 1; i < v.axis.size(); ++i) v.length_mm += (v.axis[i] - v.axis[i - 1]).norm();
}

/// the convex hull of two spheres (a, ra) and (b, rb): a swept sphere with linear radius
struct RoundCone {
  Vec3 a, axis;               // start and unit axis
  double length = 0.0;        // |b - a|
  double ra = 0.0, rb = 0.0;
  double s = 0.0, c = 1.0;    // tangent-line normal (s, c) in the (axial, radial) half-plane
  bool nested = false;        // one sphere holds the other: the cone is the bigger sphere
  Vec3 big_centre;
  double big_radius = 0.0;
  Vec3 mid;                   // bounding sphere: centre and radius
  double bound = 0.0;
  Vec3 lo, hi;                // bounding box of the solid, mm
  int vessel = 0;
};

RoundCone make_round_cone(const Vec3& a, const Vec3& b, double ra, double rb, int vessel) {
  RoundCone g;
  g.a = a;
  g.ra = ra;
  g.rb = rb;
  g.vessel = vessel;
  g.length = (b - a).norm();
  g.nested = std::abs(ra - rb) >= g.length;
  if (g.nested) {
    g.big_centre = ra >= rb ? a : b;
    g.big_radius = std::max(ra, rb);
    g.axis = Vec3::UnitZ();
  } else {
    g.axis = (b - a) / g.length;
    g.s = (ra - rb) / g.length;
    g.c = std::sqrt(std::max(0.0, 1.0 - g.s * g.s));
  }
  g.mid = 0.5 * (a + b);
  g.bound = 0.5 * g.length + std::max(ra, rb);
  g.lo = (a.array() - ra).min(b.array() - rb);
  g.hi = (a.array() + ra).max(b.array() + rb);
  return g;
}

// exact signed distance, derived in the half-plane (u along the axis, v >= 0 radial) holding p:
// the circles (0,0;ra) and (L,0;rb) have the common tangent n.q = ra with n = (s, c),
// s = (ra-rb)/L; its tangent points sit at m = 0 and m = L c along m = (c, -s). A point whose
// foot on the tangent falls before A (m < 0) or past B (m > L c) is nearest to that sphere;
// otherwise to the tangent line. Inside, the same pieces give the exact depth (the solid is
// convex and axially symmetric).
double signed_distance(const RoundCone& g, const Vec3& p) {
  if (g.nested) return (p - g.big_centre).norm() - g.big_radius;
  const Vec3 q = p - g.a;
  const double u = q.dot(g.axis);
  const double v = std::sqrt(std::max(0.0, q.squaredNorm() - u * u));
  const double m = u * g.c - v * g.s;
  if (m < 0.0) return std::sqrt(u * u + v * v) - g.ra;
  if (m > g.length * g.c) {
    const double du = u - g.length;
    return std::sqrt(du * du + v * v) - g.rb;
  }
  return u * g.s + v * g.c - g.ra;
}

/// union signed distance over `cones`: exact outside, a lower bound on the depth inside
double union_distance(const std::vector<RoundCone>& cones, const Vec3& p) {
  double d = kInf;
  for (const RoundCone& g : cones) d = std::min(d, signed_distance(g, p));
  return d;
}

// ---------------------------------------------------------------------------------------------
// largest inscribed sphere of the union, from the analytic geometry

/// ~evenly spread unit directions (Fibonacci sphere)
std::vector<Vec3> fibonacci_directions(int n) {
  std::vector<Vec3> dirs;
  dirs.reserve(static_cast<size_t>(n));
  const double golden = kPi * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - (2.0 * i + 1.0) / n;
    const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
    const double phi = golden * i;
    dirs.emplace_back(r * std::cos(phi), r * std::sin(phi), z);
  }
  return dirs;
}

/// depth of `x` in the union of `cones` (max over the cones holding it; < 0 outside all)
double union_depth(const std::vector<const RoundCone*>& cones, const Vec3& x) {
  double depth = -kInf;
  for (const RoundCone* g : cones) {
    const double reach = g->bound;
    if ((x - g->mid).squaredNorm() >= reach * reach) continue;
    depth = std::max(depth, -signed_distance(*g, x));
  }
  return depth;
}

/// distance from p along unit u to the union's boundary by sphere tracing; `cap` when farther
double exit_distance(const std::vector<const RoundCone*>& cones, const Vec3& p, const Vec3& u,
                     double cap) {
  double t = 0.0;
  for (int it = 0; it < 600; ++it) {
    const double depth = union_depth(cones, p + t * u);
    if (depth < 1e-7) return t;
    t += depth;
    if (t >= cap) return cap;
  }
  return cap;
}

/// the minimum over directions of the exit distance, refined by a pattern search on the sphere
double min_exit_distance(const std::vector<const RoundCone*>& cones, const Vec3& p,
                         const std::vector<Vec3>& dirs, double cap) {
  std::vector<std::pair<double, int>> hits;
  hits.reserve(dirs.size());
  for (size_t i = 0; i < dirs.size(); ++i)
    hits.emplace_back(exit_distance(cones, p, dirs[i], cap), static_cast<int>(i));
  const size_t starts = std::min<size_t>(3, hits.size());
  std::partial_sort(hits.begin(), hits.begin() + static_cast<std::ptrdiff_t>(starts), hits.end());
  double best = hits.front().first;
  for (size_t h = 0; h < starts; ++h) {
    Vec3 u = dirs[static_cast<size_t>(hits[h].second)];
    double t = hits[h].first;
    double step = 0.1;  // radians, about half the spacing of the starting directions
    for (int it = 0; it < 200 && step > 2e-5; ++it) {
      const Vec3 helper = std::abs(u.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
      const Vec3 e1 = u.cross(helper).normalized();
      const Vec3 e2 = u.cross(e1);
      Vec3 best_u = u;
      double best_t = t;
      for (int q = 0; q < 8; ++q) {
        const double ang = q * kPi / 4.0;
        const Vec3 w = (u + std::tan(step) * (std::cos(ang) * e1 + std::sin(ang) * e2)).normalized();
        const double tw = exit_distance(cones, p, w, cap);
        if (tw < best_t) {
          best_t = tw;
          best_u = w;
        }
      }
      if (best_t < t) {
        u = best_u;
        t = best_t;
      } else {
        step *= 0.5;
      }
    }
    best = std::min(best, t);
  }
  return best;
}

/// radius of the largest sphere centred at p inside the union of `cones` (p inside)
double inscribed_radius(const std::vector<RoundCone>& cones, const Vec3& p, const std::vector<Vec3>& dirs) {
  const double lower = -union_distance(cones, p);
  VASCULAB_DEMAND(lower > 0.0, "centreline node outside its own tube");
  // only cones reaching within `reach` of p can bound a sphere of radius < reach; grow the reach
  // until the answer is below it, which makes the answer exact for the whole union.
  double reach = 1.25 * lower + 2.0;
  for (int attempt = 0;; ++attempt) {
    VASCULAB_DEMAND(attempt < 12, "inscribed sphere search did not converge");
    std::vector<const RoundCone*> near;
    for (const RoundCone& g : cones)
      if (signed_distance(g, p) < reach) near.push_back(&g);
    const double r = min_exit_distance(near, p, dirs, reach);
    if (r < reach * (1.0 - 1e-9)) return std::max(r, lower);
    reach *= 2.0;
  }
}

// ---------------------------------------------------------------------------------------------
// small helpers

/// runs body(i) for i in [0, count) on up to two threads; `tick(done)` runs on the calling thread
template <class Body, class Tick>
void parallel_for(size_t count, const Body& body, const Tick& tick) {
  std::atomic<size_t> next{0};
  std::atomic<size_t> done{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  auto work = [&](bool caller) {
    for (;;) {
      const size_t i = next.fetch_add(1);
      if (i >= count) break;
      try {
        body(i);
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!error) error = std::current_exception();
        next.store(count);
      }
      const size_t d = done.fetch_add(1) + 1;
      if (caller) tick(d);
    }
  };
  const unsigned hw = std::thread::hardware_concurrency();
  std::thread helper;
  if (hw > 1 && count > 1) helper = std::thread(work, false);
  work(true);
  if (helper.joinable()) helper.join();
  if (error) std::rethrow_exception(error);
}

uint64_t splitmix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

/// fraction covered by a structure whose boundary is `d` mm away (d < 0 inside) under a
/// Gaussian blur of `sigma` mm: Phi(-d / sigma)
double coverage(double d, double sigma) {
  const double z = d / sigma;
  if (z > 8.0) return 0.0;
  if (z < -8.0) return 1.0;
  return 0.5 * std::erfc(z / std::sqrt(2.0));
}

/// first-order signed distance to an axial ellipse (exact on its axes and near its boundary)
double ellipse_distance(const AxialEllipse& e, double x, double y) {
  const double u = (x - e.cx) / e.ax;
  const double v = (y - e.cy) / e.ay;
  const double k = std::sqrt(u * u + v * v);
  if (k < 1e-12) return -std::min(e.ax, e.ay);
  const double g = std::sqrt((u / e.ax) * (u / e.ax) + (v / e.ay) * (v / e.ay)) / k;
  return (k - 1.0) / g;
}

Json vec_json(const Vec3& v) { return Json::array({v.x(), v.y(), v.z()}); }

Json ellipse_json(const AxialEllipse& e) {
  return Json{{"centre_mm", {e.cx, e.cy}}, {"semi_axes_mm", {e.ax, e.ay}}};
}

std::string number(double x) {
  std::ostringstream s;
  s << x;
  return s.str();
}

void validate(const PhantomOptions& o) {
  if (o.anatomy != "aorto-iliac" && o.anatomy != "arch")
    throw InputError("--anatomy", "unknown anatomy '" + o.anatomy + "'; accepted: aorto-iliac, arch");
  for (int64_t n : o.size)
    if (n < 1 || n > 4096) {
      std::ostringstream m;
      m << "each size must be 1..4096 voxels; got " << o.size[0] << "x" << o.size[1] << "x" << o.size[2];
      throw InputError("--size", m.str());
    }
  for (int a = 0; a < 3; ++a)
    if (!(o.spacing_mm[a] > 0.0 && o.spacing_mm[a] <= 10.0)) {
      std::ostringstream m;
      m << "each spacing must be > 0 and <= 10 mm; got " << o.spacing_mm[0] << "," << o.spacing_mm[1] << ","
        << o.spacing_mm[2];
      throw InputError("--spacing", m.str());
    }
  if (!(o.noise_hu >= 0.0 && std::isfinite(o.noise_hu)))
    throw InputError("--noise", "noise sigma must be a finite number >= 0 HU; got " + number(o.noise_hu));
  if (!(o.psf_sigma_mm >= 0.0 && std::isfinite(o.psf_sigma_mm)))
    throw InputError("--psf", "PSF sigma must be a finite number >= 0 mm; got " + number(o.psf_sigma_mm));
}

/// position at arc length `s` along the polyline `axis`
Vec3 point_along(const std::vector<Vec3>& axis, double s) {
  double acc = 0.0;
  for (size_t i = 1; i < axis.size(); ++i) {
    const double seg = (axis[i] - axis[i - 1]).norm();
    if (acc + seg >= s && seg > 0.0) return axis[i - 1] + (s - acc) / seg * (axis[i] - axis[i - 1]);
    acc += seg;
  }
  return axis.back();
}

}  // namespace

// ---------------------------------------------------------------------------------------------

Phantom make_phantom(const PhantomOptions& options, Progress* progress) {
  validate(options);
  if (progress) progress->begin("phantom");
  auto report = [progress](double fraction) {
    if (progress) progress->update(fraction);
  };

  const Anatomy anatomy = options.anatomy == "arch" ? arch_anatomy() : aorto_iliac_anatomy();
  const Hu hu;

  // grid centred on the body centre (the LPS origin)
  ImageGeometry geo;
  geo.size = options.size;
  geo.spacing_mm = options.spacing_mm;
  geo.direction = Mat3::Identity();
  for (int a = 0; a < 3; ++a)
    geo.origin_mm[a] = -0.5 * static_cast<double>(geo.size[a] - 1) * geo.spacing_mm[a];

  // partial volume: PSF plus box integration over the voxel (variance s^2/12, averaged over axes)
  const double sigma =
      std::sqrt(options.psf_sigma_mm * options.psf_sigma_mm + geo.spacing_mm.squaredNorm() / 36.0);
  const double band = 6.0 * sigma;  // beyond this the lumen's coverage is 0 or 1 (to 1e-9)

  // vessels and their round cones
  const size_t nv = anatomy.vessels.size();
  std::vector<Vessel> vessels(nv);
  for (size_t vi = 0; vi < nv; ++vi) {
    const VesselSpec& spec = anatomy.vessels[vi];
    std::vector<Vec3> controls = spec.points;
    Vessel& v = vessels[vi];
    v.parent = spec.parent;
    if (spec.parent >= 0) {
      VASCULAB_DEMAND(static_cast<size_t>(spec.parent) < vi, "parent vessels come first");
      const Vessel& par = vessels[static_cast<size_t>(spec.parent)];
      size_t best = 0;
      for (size_t k = 1; k < par.axis.size(); ++k)
        if ((par.axis[k] - spec.junction_hint).squaredNorm() < (par.axis[best] - spec.junction_hint).squaredNorm())
          best = k;
      v.parent_sample = static_cast<int>(best);
      controls.insert(controls.begin(), par.axis[best]);
    }
    sample_vessel(controls, spec.radii, v);
  }
  std::vector<RoundCone> cones;
  for (size_t vi = 0; vi < nv; ++vi) {
    const Vessel& v = vessels[vi];
    for (size_t k = 0; k + 1 < v.axis.size(); ++k)
      cones.push_back(make_round_cone(v.axis[k], v.axis[k + 1], v.radius[k], v.radius[k + 1], static_cast<int>(vi)));
  }

  // centreline: one node per sample; a branch's first node is its parent's junction node
  Phantom ph;
  Centreline& cl = ph.centreline;
  std::vector<std::vector<int32_t>> node_ids(nv);
  for (size_t vi = 0; vi < nv; ++vi) {
    const Vessel& v = vessels[vi];
    for (size_t k = 0; k < v.axis.size(); ++k) {
      if (k == 0 && v.parent >= 0)
        node_ids[vi].push_back(node_ids[static_cast<size_t>(v.parent)][static_cast<size_t>(v.parent_sample)]);
      else
        node_ids[vi].push_back(cl.add_node(v.axis[k], v.radius[k]));
    }
  }
  // branches: the root is split into runs between the junctions along it
  for (size_t vi = 0; vi < nv; ++vi) {
    const Vessel& v = vessels[vi];
    const VesselSpec& spec = anatomy.vessels[vi];
    std::vector<size_t> cuts{0};
    for (size_t ci = 0; ci < nv; ++ci)
      if (vessels[ci].parent == static_cast<int>(vi)) {
        const size_t at = static_cast<size_t>(vessels[ci].parent_sample);
        if (at > 0 && at + 1 < v.axis.size()) cuts.push_back(at);
      }
    cuts.push_back(v.axis.size() - 1);
    std::sort(cuts.begin(), cuts.end());
    cuts.erase(std::unique(cuts.begin(), cuts.end()), cuts.end());
    for (size_t p = 0; p + 1 < cuts.size(); ++p) {
      std::vector<int32_t> run(node_ids[vi].begin() + static_cast<std::ptrdiff_t>(cuts[p]),
                               node_ids[vi].begin() + static_cast<std::ptrdiff_t>(cuts[p + 1]) + 1);
      std::string name = p < spec.piece_names.size() ? spec.piece_names[p] : spec.name;
      cl.add_branch(std::move(name), std::move(run));
    }
  }
  // parents: the earlier branch that ends where a branch starts (the previous run of the same
  // vessel, or the parent vessel's run that ends at the junction)
  for (size_t b = 0; b < cl.branches.size(); ++b)
    for (size_t q = 0; q < b; ++q)
      if (cl.branches[q].nodes.back() == cl.branches[b].nodes.front()) {
        cl.branches[b].parent = static_cast<int32_t>(q);
        break;
      }
  // node radii: the tube radius, except where another vessel comes within reach of the sphere;
  // there the largest inscribed sphere of the union is found numerically
  std::vector<int32_t> numeric;
  {
    std::vector<int> node_vessel(cl.nodes.size(), -1);
    for (size_t vi = 0; vi < nv; ++vi)
      for (int32_t id : node_ids[vi])
        if (node_vessel[static_cast<size_t>(id)] < 0) node_vessel[static_cast<size_t>(id)] = static_cast<int>(vi);
    for (size_t id = 0; id < cl.nodes.size(); ++id) {
      const Vec3& p = cl.nodes[id].position_mm;
      const double r = cl.nodes[id].radius_mm;
      bool near_other = false;
      for (const RoundCone& g : cones)
        if (g.vessel != node_vessel[id] && signed_distance(g, p) < r + 1e-6) {
          near_other = true;
          break;
        }
      if (near_other) numeric.push_back(static_cast<int32_t>(id));
    }
  }
  const std::vector<Vec3> dirs = fibonacci_directions(500);
  const double total_work = static_cast<double>(numeric.size()) * 0.02 + static_cast<double>(geo.size[2]);
  std::vector<double> mis(numeric.size(), 0.0);
  parallel_for(
      numeric.size(),
      [&](size_t i) { mis[i] = inscribed_radius(cones, cl.nodes[static_cast<size_t>(numeric[i])].position_mm, dirs); },
      [&](size_t done) { report(0.02 * static_cast<double>(done) / total_work); });
  for (size_t i = 0; i < numeric.size(); ++i) cl.nodes[static_cast<size_t>(numeric[i])].radius_mm = mis[i];

  // landmarks
  for (const LandmarkSpec& ls : anatomy.landmarks) {
    const Vessel& v = vessels[static_cast<size_t>(ls.vessel)];
    Vec3 at = v.axis.front();
    switch (ls.where) {
      case Where::Start: at = v.axis.front(); break;
      case Where::End: at = v.axis.back(); break;
      case Where::BackFromEnd: at = point_along(v.axis, std::max(0.0, v.length_mm - ls.back_mm)); break;
      case Where::Ostium: {
        // where the branch's centreline crosses its parent's wall
        std::vector<RoundCone> wall;
        for (const RoundCone& g : cones)
          if (g.vessel == v.parent) wall.push_back(g);
        size_t k = 1;
        while (k < v.axis.size() && union_distance(wall, v.axis[k]) < 0.0) ++k;
        VASCULAB_DEMAND(k < v.axis.size(), "branch never leaves its parent");
        Vec3 in = v.axis[k - 1], out = v.axis[k];
        for (int it = 0; it < 60; ++it) {
          const Vec3 m = 0.5 * (in + out);
          (union_distance(wall, m) < 0.0 ? in : out) = m;
        }
        at = 0.5 * (in + out);
        break;
      }
    }
    ph.landmarks.push_back({ls.name, at});
  }

  // background tissues per axial position (they do not vary along z)
  const int64_t nx = geo.size[0], ny = geo.size[1], nz = geo.size[2];
  const size_t slice = static_cast<size_t>(nx * ny);
  std::vector<float> background(slice);
  for (int64_t j = 0; j < ny; ++j)
    for (int64_t i = 0; i < nx; ++i) {
      const double x = geo.origin_mm.x() + static_cast<double>(i) * geo.spacing_mm.x();
      const double y = geo.origin_mm.y() + static_cast<double>(j) * geo.spacing_mm.y();
      double v = hu.air;
      double a = coverage(ellipse_distance(anatomy.body_outer, x, y), sigma);
      v += (hu.fat - v) * a;
      a = coverage(ellipse_distance(anatomy.body_inner, x, y), sigma);
      v += (hu.soft_tissue - v) * a;
      a = coverage(ellipse_distance(anatomy.vertebra, x, y), sigma);
      v += (hu.vertebra - v) * a;
      background[static_cast<size_t>(i + nx * j)] = static_cast<float>(v);
    }

  // voxels, in slabs of slices: lumen distance band, blend, mask, noise
  ph.ct = Image<int16_t>(geo);
  ph.lumen = Image<uint8_t>(geo);
  constexpr int64_t kSlab = 8;
  const size_t slabs = static_cast<size_t>((nz + kSlab - 1) / kSlab);
  auto index_range = [&](double lo, double hi, int a, int64_t& first, int64_t& last) {
    const double o = geo.origin_mm[a], s = geo.spacing_mm[a];
    first = std::max<int64_t>(0, static_cast<int64_t>(std::ceil((lo - o) / s)));
    last = std::min<int64_t>(geo.size[a] - 1, static_cast<int64_t>(std::floor((hi - o) / s)));
  };
  auto do_slab = [&](size_t slab_index) {
    const int64_t k0 = static_cast<int64_t>(slab_index) * kSlab;
    const int64_t k1 = std::min(nz, k0 + kSlab);
    std::vector<float> dist(slice * static_cast<size_t>(k1 - k0), std::numeric_limits<float>::infinity());
    for (const RoundCone& g : cones) {
      int64_t i0, i1, j0, j1, q0, q1;
      index_range(g.lo.z() - band, g.hi.z() + band, 2, q0, q1);
      q0 = std::max(q0, k0);
      q1 = std::min(q1, k1 - 1);
      if (q0 > q1) continue;
      index_range(g.lo.x() - band, g.hi.x() + band, 0, i0, i1);
      index_range(g.lo.y() - band, g.hi.y() + band, 1, j0, j1);
      for (int64_t k = q0; k <= q1; ++k)
        for (int64_t j = j0; j <= j1; ++j) {
          float* row = dist.data() + slice * static_cast<size_t>(k - k0) + static_cast<size_t>(nx * j);
          Vec3 p(0.0, geo.origin_mm.y() + static_cast<double>(j) * geo.spacing_mm.y(),
                 geo.origin_mm.z() + static_cast<double>(k) * geo.spacing_mm.z());
          for (int64_t i = i0; i <= i1; ++i) {
            p.x() = geo.origin_mm.x() + static_cast<double>(i) * geo.spacing_mm.x();
            const float d = static_cast<float>(signed_distance(g, p));
            if (d < row[i]) row[i] = d;
          }
        }
    }
    for (int64_t k = k0; k < k1; ++k) {
      // noise: one mt19937_64 stream per slice, seeded from (seed, slice), Box-Muller pairs
      std::mt19937_64 rng(splitmix64(options.seed ^ splitmix64(static_cast<uint64_t>(k))));
      const float* dk = dist.data() + slice * static_cast<size_t>(k - k0);
      int16_t* out = ph.ct.voxels.data() + slice * static_cast<size_t>(k);
      uint8_t* mask = ph.lumen.voxels.data() + slice * static_cast<size_t>(k);
      double spare = 0.0;
      bool have_spare = false;
      for (size_t q = 0; q < slice; ++q) {
        const double d = dk[q];
        const double bg = background[q];
        double v = bg;
        if (d < band) v += (hu.lumen - bg) * coverage(d, sigma);
        mask[q] = d < 0.0 ? 1 : 0;
        if (options.noise_hu > 0.0) {
          double n;
          if (have_spare) {
            n = spare;
            have_spare = false;
          } else {
            const double u1 = static_cast<double>((rng() >> 11) + 1) * 0x1.0p-53;  // (0, 1]
            const double u2 = static_cast<double>(rng() >> 11) * 0x1.0p-53;        // [0, 1)
            const double rad = std::sqrt(-2.0 * std::log(u1));
            n = rad * std::cos(2.0 * kPi * u2);
            spare = rad * std::sin(2.0 * kPi * u2);
            have_spare = true;
          }
          v += options.noise_hu * n;
        }
        out[q] = static_cast<int16_t>(std::clamp(std::floor(v + 0.5), -32768.0, 32767.0));
      }
    }
  };
  parallel_for(slabs, do_slab, [&](size_t done) {
    const double slices_done = std::min<double>(static_cast<double>(nz), static_cast<double>(done * kSlab));
    report((0.02 * static_cast<double>(numeric.size()) + slices_done) / total_work);
  });

  // every parameter, as JSON
  Json j;
  j["generator"] = "vasculab phantom";
  j["anatomy"] = anatomy.name;
  j["frame"] = "LPS";
  j["units"] = "mm";
  j["size"] = {geo.size[0], geo.size[1], geo.size[2]};
  j["spacing_mm"] = vec_json(geo.spacing_mm);
  j["origin_mm"] = vec_json(geo.origin_mm);
  j["direction"] = Json::array({Json::array({1, 0, 0}), Json::array({0, 1, 0}), Json::array({0, 0, 1})});
  j["body_centre_mm"] = {0.0, 0.0, 0.0};
  j["noise_hu"] = options.noise_hu;
  j["noise_model"] = "white Gaussian; one mt19937_64 stream per slice k seeded splitmix64(seed ^ splitmix64(k)); Box-Muller";
  j["psf_sigma_mm"] = options.psf_sigma_mm;
  j["blur_sigma_mm"] = sigma;
  j["seed"] = options.seed;
  j["hu"] = {{"air", hu.air}, {"fat", hu.fat}, {"soft_tissue", hu.soft_tissue}, {"vertebra", hu.vertebra},
             {"lumen", hu.lumen}};
  j["body_outer"] = ellipse_json(anatomy.body_outer);
  j["body_inner"] = ellipse_json(anatomy.body_inner);
  j["vertebra"] = ellipse_json(anatomy.vertebra);
  j["axial_shapes_note"] = "body_outer, body_inner (fat inside outer, soft tissue inside inner) and vertebra are "
                           "ellipses in the axial plane extruded along z";
  Json jv = Json::array();
  for (size_t vi = 0; vi < nv; ++vi) {
    const Vessel& v = vessels[vi];
    const VesselSpec& spec = anatomy.vessels[vi];
    Json e;
    e["name"] = spec.name;
    e["parent"] = spec.parent >= 0 ? Json(anatomy.vessels[static_cast<size_t>(spec.parent)].name) : Json(nullptr);
    Json cp = Json::array();
    for (const Vec3& c : v.controls) cp.push_back(vec_json(c));
    e["control_points_mm"] = cp;
    e["control_radii_mm"] = spec.radii;
    e["length_mm"] = v.length_mm;
    e["samples"] = v.axis.size();
    jv.push_back(e);
  }
  j["vessels"] = jv;
  j["curve"] = "centripetal Catmull-Rom through the control points, sampled ~1 mm; radius smoothstep between "
               "control points; lumen = union of round cones between consecutive samples";
  Json jl = Json::object();
  for (const Landmark& l : ph.landmarks) jl[l.name] = vec_json(l.position_mm);
  j["landmarks"] = jl;
  ph.parameters_json = j.dump(2) + "\n";

  if (progress) progress->end();
  return ph;
}

void write_phantom(const Phantom& phantom, const std::filesystem::path& folder) {
  std::error_code ec;
  std::filesystem::create_directories(folder, ec);
  if (ec || !std::filesystem::is_directory(folder))
    throw InputError(folder.string(), "cannot create the output folder" + (ec ? ": " + ec.message() : std::string()));
  write_image(AnyImage(phantom.ct), folder / "ct.mha");
  write_image(AnyImage(phantom.lumen), folder / "lumen.mha");
  write_centreline(phantom.centreline, folder / "centreline.vtp");
  Json lm = Json::object();
  for (const Landmark& l : phantom.landmarks) lm[l.name] = vec_json(l.position_mm);
  const Json doc = {{"frame", "LPS"}, {"units", "mm"}, {"landmarks", lm}};
  write_text_file(folder / "landmarks.json", doc.dump(2) + "\n");
  write_text_file(folder / "phantom.json", phantom.parameters_json);
}

}  // namespace vasculab
