// DRR ray casting (drr.h): HU -> mu, exact voxel traversal and trilinear sampling over row blocks.
#include "vasculab/simulator/drr.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <thread>
#include <variant>

#include "vasculab/common/atomic_file.h"
#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"

namespace vasculab {

namespace {

constexpr float kInfF = std::numeric_limits<float>::infinity();
constexpr double kAirHu = -950.0;  // physical mode: at or below this, air (mu = 0)

// a ray in the volume's continuous index space, shifted so that voxel i spans [i, i+1): q(t) =
// q0 + t e with t in mm along the physical ray (e = M^-1 d for the unit physical direction d)
struct IndexRay {
  double q0[3];
  double e[3];
};

// a box of voxels [lo, hi) per index axis
struct VoxelBox {
  int64_t lo[3], hi[3];
};
VoxelBox whole(const int64_t n[3]) { return VoxelBox{{0, 0, 0}, {n[0], n[1], n[2]}}; }

// the part [t0, t1] (mm) of a ray inside the box [lo, hi) and not behind its start; false when empty
bool clip(const IndexRay& r, const VoxelBox& box, double t_end, double& t0, double& t1, bool& ends_inside) {
  t0 = 0.0;
  t1 = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (box.hi[a] <= box.lo[a]) return false;
    if (std::abs(r.e[a]) < 1e-300) {
      if (r.q0[a] < static_cast<double>(box.lo[a]) || r.q0[a] >= static_cast<double>(box.hi[a])) return false;
      continue;
    }
    const double inv = 1.0 / r.e[a];
    double ta = (static_cast<double>(box.lo[a]) - r.q0[a]) * inv, tb = (static_cast<double>(box.hi[a]) - r.q0[a]) * inv;
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
  }
  ends_inside = t_end < t1;
  t1 = std::min(t1, t_end);
  return t0 < t1;
}

// exact integral of the piecewise-constant volume along r over [t0, t1] (Amanatides-Woo
// traversal: every crossing of a voxel boundary ends a segment; t relative to t0, in float). A
// branch-free slice-by-slice variant measured 3x slower: its load addresses wait on the crossings.
template <bool kEndsInside>
float traverse_exact_loop(const float* mu, const int64_t n[3], const VoxelBox& box, const IndexRay& r, double t0, double t1) {
  // the entry cell (found a little inside the ray's part in the box), the next boundary on each
  // axis, the cells left to enter
  const double tm = t0 + 0.5 * std::min(t1 - t0, 1e-3);
  const int64_t stride[3] = {1, n[0], n[0] * n[1]};
  int64_t c[3], left[3], step_off[3];
  float tnext[3], tdelta[3];
  for (int a = 0; a < 3; ++a) {
    const double q = r.q0[a] + tm * r.e[a];
    c[a] = std::clamp<int64_t>(static_cast<int64_t>(std::floor(q)), box.lo[a], box.hi[a] - 1);
    if (r.e[a] > 1e-300) {
      tnext[a] = static_cast<float>((static_cast<double>(c[a] + 1) - r.q0[a]) / r.e[a] - t0);
      tdelta[a] = static_cast<float>(1.0 / r.e[a]);
      left[a] = box.hi[a] - 1 - c[a];
      step_off[a] = stride[a];
    } else if (r.e[a] < -1e-300) {
      tnext[a] = static_cast<float>((static_cast<double>(c[a]) - r.q0[a]) / r.e[a] - t0);
      tdelta[a] = static_cast<float>(-1.0 / r.e[a]);
      left[a] = c[a] - box.lo[a];
      step_off[a] = -stride[a];
    } else {
      tnext[a] = kInfF;
      tdelta[a] = 0.0f;
      left[a] = std::numeric_limits<int64_t>::max();
      step_off[a] = 0;
    }
  }
  const float tend = static_cast<float>(t1 - t0);
  const float* p = mu + c[0] + stride[1] * c[1] + stride[2] * c[2];
  // the ray's dominant axis (most crossings) is tested first
  int d0 = 0;
  for (int a = 1; a < 3; ++a)
    if (std::abs(r.e[a]) > std::abs(r.e[d0])) d0 = a;
  const int d1 = (d0 + 1) % 3, d2 = (d0 + 2) % 3;
  float tx = tnext[d0], ty = tnext[d1], tz = tnext[d2];
  int64_t lx = left[d0], ly = left[d1], lz = left[d2];
  const float dx = tdelta[d0], dy = tdelta[d1], dz = tdelta[d2];
  const int64_t ox = step_off[d0], oy = step_off[d1], oz = step_off[d2];
  float tc = 0.0f, acc = 0.0f;
  // a segment ends at the ray's end inside the box, or at the box's exit (no cell left)
  for (;;) {
    if (tx <= ty && tx <= tz) {
      if (kEndsInside && tx >= tend) break;
      acc += *p * (tx - tc);
      if (lx-- == 0) return acc;
      tc = tx;
      tx += dx;
      p += ox;
    } else if (ty <= tz) {
      if (kEndsInside && ty >= tend) break;
      acc += *p * (ty - tc);
      if (ly-- == 0) return acc;
      tc = ty;
      ty += dy;
      p += oy;
    } else {
      if (kEndsInside && tz >= tend) break;
      acc += *p * (tz - tc);
      if (lz-- == 0) return acc;
      tc = tz;
      tz += dz;
      p += oz;
    }
  }
  return acc + *p * (tend - tc);
}

// the loop without the end test when the ray leaves the box before it ends (the usual case: the
// detector is outside the volume)
float traverse_exact(const float* mu, const int64_t n[3], const VoxelBox& box, const IndexRay& r, double t0, double t1, bool ends_inside) {
  return ends_inside ? traverse_exact_loop<true>(mu, n, box, r, t0, t1) : traverse_exact_loop<false>(mu, n, box, r, t0, t1);
}

// trilinear samples of mu where the ray crosses the centre plane of each slice of its dominant
// index axis a (Joseph's method: there trilinear is bilinear in the other two axes), each
// weighted by the slice's length along the ray, the first and last cut to [t0, t1]; samples
// beyond the outermost voxel centres take the edge values
float traverse_trilinear(const float* mu, const int64_t n[3], const IndexRay& r, double t0, double t1) {
  int a = 0;
  for (int k = 1; k < 3; ++k)
    if (std::abs(r.e[k]) > std::abs(r.e[a])) a = k;
  const int b = (a + 1) % 3, c = (a + 2) % 3;
  const int64_t stride[3] = {1, n[0], n[0] * n[1]};
  // voxel centres at integers: along a, centre plane k is crossed at t = (k + 0.5 - q0a) / ea
  const double ea = r.e[a], da = 1.0 / std::abs(ea);
  const double qa0 = r.q0[a] + t0 * ea - 0.5, qa1 = r.q0[a] + t1 * ea - 0.5;  // centre coordinates at the ends
  const double lo = std::min(qa0, qa1), hi = std::max(qa0, qa1);
  const int64_t k0 = std::max<int64_t>(0, static_cast<int64_t>(std::ceil(lo - 0.5))),
                k1 = std::min<int64_t>(n[a] - 1, static_cast<int64_t>(std::floor(hi + 0.5)));
  if (k1 < k0) return 0.0f;
  // b and c at the centre plane k: linear in k
  const double sb = r.e[b] / ea, sc = r.e[c] / ea;
  const double b0 = r.q0[b] - 0.5 + (0.5 - r.q0[a]) * sb, c0 = r.q0[c] - 0.5 + (0.5 - r.q0[a]) * sc;
  const float bmax = static_cast<float>(n[b] - 1), cmax = static_cast<float>(n[c] - 1);
  const int64_t ib_max = std::max<int64_t>(n[b] - 2, 0), ic_max = std::max<int64_t>(n[c] - 2, 0);
  const int64_t ob = n[b] > 1 ? stride[b] : 0, oc = n[c] > 1 ? stride[c] : 0;
  auto sample = [&](int64_t k) {
    const float qb = std::clamp(static_cast<float>(b0 + k * sb), 0.0f, bmax);
    const float qc = std::clamp(static_cast<float>(c0 + k * sc), 0.0f, cmax);
    const int64_t ib = std::min(static_cast<int64_t>(qb), ib_max), ic = std::min(static_cast<int64_t>(qc), ic_max);
    const float fb = qb - static_cast<float>(ib), fc = qc - static_cast<float>(ic);
    const float* p = mu + k * stride[a] + ib * stride[b] + ic * stride[c];
    const float v0 = p[0] + fb * (p[ob] - p[0]), v1 = p[oc] + fb * (p[oc + ob] - p[oc]);
    return v0 + fc * (v1 - v0);
  };
  float acc = 0.0f;
  for (int64_t k = k0; k <= k1; ++k) acc += sample(k);
  // the end slices count only their part inside [lo, hi] (centre coordinates along a)
  auto inside = [&](int64_t k) { return std::max(0.0, std::min(hi, k + 0.5) - std::max(lo, k - 0.5)); };
  double sum = acc - (1.0 - inside(k0)) * sample(k0);
  if (k1 != k0) sum -= (1.0 - inside(k1)) * sample(k1);
  return static_cast<float>(sum * da);
}

template <class T>
void convert(const Image<T>& img, HuMode mode, std::vector<float>& out) {
  out.resize(img.voxels.size());
  if constexpr (sizeof(T) <= 2) {
    // 8- and 16-bit voxels: a table of every value
    std::vector<float> table(65536);
    for (int v = 0; v < 65536; ++v) {
      const T x = static_cast<T>(v);
      table[static_cast<uint16_t>(x)] = mu_per_mm_from_hu(static_cast<double>(x), mode);
    }
    for (size_t i = 0; i < img.voxels.size(); ++i) out[i] = table[static_cast<uint16_t>(img.voxels[i])];
  } else {
    for (size_t i = 0; i < img.voxels.size(); ++i) out[i] = mu_per_mm_from_hu(static_cast<double>(img.voxels[i]), mode);
  }
}

}  // namespace

float mu_per_mm_from_hu(double hu, HuMode mode) {
  if (!std::isfinite(hu)) return 0.0f;
  if (mode == HuMode::kPlastimatch) return hu > -800.0 ? static_cast<float>(0.022 * (1.0 + hu / 1000.0)) : 0.0f;
  // air (and the CT's noise about -1000 HU) below -950 HU is 0: its attenuation (0.1% of
  // water's) is below the noise, and the body's box of non-zero voxels stays tight
  if (hu <= kAirHu) return 0.0f;
  if (hu <= 0.0) return static_cast<float>(kMuWater60keVPerMm * (1.0 + hu / 1000.0));
  return static_cast<float>(kMuWater60keVPerMm + hu * (kMuBone60keVPerMm - kMuWater60keVPerMm) / kBoneHu);
}

HuMode parse_hu_mode(const std::string& name) {
  if (name == "physical") return HuMode::kPhysical;
  if (name == "plastimatch") return HuMode::kPlastimatch;
  throw InputError("--hu-mode", "\"" + name + "\" is not a HU conversion: accepted physical, plastimatch");
}

DrrAlgorithm parse_drr_algorithm(const std::string& name) {
  if (name == "exact") return DrrAlgorithm::kExact;
  if (name == "trilinear") return DrrAlgorithm::kTrilinear;
  throw InputError("--algorithm", "\"" + name + "\" is not a ray casting algorithm: accepted exact, trilinear");
}

AttenuationVolume make_attenuation_volume(const AnyImage& ct, HuMode mode) {
  AttenuationVolume v;
  v.geometry = geometry_of(ct);
  if (v.geometry.voxel_count() == 0) throw InputError("CT", "the volume is empty (no voxels)");
  std::visit([&](const auto& img) { convert(img, mode, v.mu_per_mm); }, ct);
  // the box of non-zero voxels (air outside the body is 0 in both modes)
  const int64_t nx = v.geometry.size[0], ny = v.geometry.size[1], nz = v.geometry.size[2];
  int64_t lo[3] = {nx, ny, nz}, hi[3] = {0, 0, 0};
  for (int64_t k = 0; k < nz; ++k)
    for (int64_t j = 0; j < ny; ++j) {
      const float* row = v.mu_per_mm.data() + static_cast<size_t>(nx * (j + ny * k));
      int64_t i0 = 0, i1 = nx;
      while (i0 < nx && row[i0] == 0.0f) ++i0;
      if (i0 == nx) continue;
      while (row[i1 - 1] == 0.0f) --i1;
      lo[0] = std::min(lo[0], i0), hi[0] = std::max(hi[0], i1);
      lo[1] = std::min(lo[1], j), hi[1] = std::max(hi[1], j + 1);
      lo[2] = std::min(lo[2], k), hi[2] = std::max(hi[2], k + 1);
    }
  for (int a = 0; a < 3; ++a) {
    v.nonzero_lo[a] = std::min(lo[a], hi[a]);
    v.nonzero_hi[a] = hi[a];
  }
  v.has_nonzero_box = true;
  return v;
}

void render_drr(const AttenuationVolume& volume, const ProjectionFrame& f, const DrrOptions& options, DrrImage& out) {
  if (options.threads < 1) throw InputError("--threads", std::to_string(options.threads) + " threads: accepted 1 or more");
  const ImageGeometry& g = volume.geometry;
  VASCULAB_DEMAND(volume.mu_per_mm.size() == g.voxel_count(), "attenuation volume and grid disagree");
  out.width = f.width;
  out.height = f.height;
  out.line_integral.resize(static_cast<size_t>(f.width) * f.height);

  // per frame: index-space source, and the pixel vectors in physical and index space
  const Mat3 minv = g.index_to_physical_matrix().inverse();
  const Vec3 q0 = minv * (f.p_source_mm - g.origin_mm) + Vec3::Constant(0.5);
  const Vec3 p00 = f.p_detector_centre_mm - 0.5 * (f.width - 1) * f.du_mm * f.u_axis - 0.5 * (f.height - 1) * f.dv_mm * f.v_axis -
                   f.p_source_mm;  // source -> pixel (0, 0)
  const Vec3 pu = f.du_mm * f.u_axis, pv = f.dv_mm * f.v_axis;
  const Vec3 e00 = minv * p00, eu = minv * pu, ev = minv * pv;
  const int64_t n[3] = {g.size[0], g.size[1], g.size[2]};
  const float* mu = volume.mu_per_mm.data();
  const VoxelBox full = whole(n);
  VoxelBox nonzero = full;
  if (volume.has_nonzero_box)
    for (int a = 0; a < 3; ++a) nonzero.lo[a] = volume.nonzero_lo[a], nonzero.hi[a] = volume.nonzero_hi[a];
  const auto& col = f.collimation_px;
  const bool exact = options.algorithm == DrrAlgorithm::kExact;

  auto do_row = [&](int v) {
    float* row = out.line_integral.data() + static_cast<size_t>(v) * f.width;
    const bool row_open = v >= col[1] && v < col[3];
    for (int u = 0; u < f.width; ++u) {
      if (!row_open || u < col[0] || u >= col[2]) {
        row[u] = kInfF;
        continue;
      }
      const Vec3 d = p00 + u * pu + v * pv;  // source -> pixel centre, mm
      const double len = d.norm();
      const Vec3 e = (e00 + u * eu + v * ev) / len;
      IndexRay r{{q0.x(), q0.y(), q0.z()}, {e.x(), e.y(), e.z()}};
      double t0, t1;
      bool inside;
      // exact rays cross only the box of non-zero voxels (zero voxels add nothing); trilinear
      // ones the whole volume (its samples interpolate across the box's edge)
      if (!clip(r, exact ? nonzero : full, len, t0, t1, inside)) {
        row[u] = 0.0f;
        continue;
      }
      row[u] = exact ? traverse_exact(mu, n, nonzero, r, t0, t1, inside) : traverse_trilinear(mu, n, r, t0, t1);
    }
  };
  // rows in blocks of 4, handed out in order to whichever thread is free
  constexpr int kBlock = 4;
  std::atomic<int> next{0};
  auto work = [&] {
    for (int b; (b = next.fetch_add(kBlock)) < f.height;)
      for (int v = b; v < std::min(b + kBlock, f.height); ++v) do_row(v);
  };
  const int extra = std::min(options.threads, std::max(1, f.height / kBlock)) - 1;
  std::vector<std::thread> pool;
  pool.reserve(static_cast<size_t>(extra));
  for (int i = 0; i < extra; ++i) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
}

double line_integral_exact(const AttenuationVolume& volume, const Vec3& p_from_mm, const Vec3& p_to_mm) {
  const ImageGeometry& g = volume.geometry;
  const Mat3 minv = g.index_to_physical_matrix().inverse();
  const double len = (p_to_mm - p_from_mm).norm();
  if (len <= 0.0) return 0.0;
  const Vec3 q0 = minv * (p_from_mm - g.origin_mm) + Vec3::Constant(0.5);
  const Vec3 e = minv * (p_to_mm - p_from_mm) / len;
  const int64_t n[3] = {g.size[0], g.size[1], g.size[2]};
  IndexRay r{{q0.x(), q0.y(), q0.z()}, {e.x(), e.y(), e.z()}};
  double t0, t1;
  bool inside;
  const VoxelBox full = whole(n);  // the reference: every voxel, zero or not
  if (!clip(r, full, len, t0, t1, inside)) return 0.0;
  return traverse_exact(volume.mu_per_mm.data(), n, full, r, t0, t1, inside);
}

namespace {
bool same_frame(const ProjectionFrame& a, const ProjectionFrame& b) {
  return a.p_source_mm == b.p_source_mm && a.p_detector_centre_mm == b.p_detector_centre_mm && a.u_axis == b.u_axis &&
         a.v_axis == b.v_axis && a.du_mm == b.du_mm && a.dv_mm == b.dv_mm && a.width == b.width && a.height == b.height &&
         a.collimation_px == b.collimation_px;
}
}  // namespace

DrrRenderer::DrrRenderer(AttenuationVolume volume, DrrOptions options) : volume_(std::move(volume)), options_(options) {
  if (options_.threads < 1) throw InputError("--threads", std::to_string(options_.threads) + " threads: accepted 1 or more");
}

const DrrImage& DrrRenderer::render(const CArmGeometry& g) {
  const ProjectionFrame f = resolve(g);
  cached_ = have_ && same_frame(f, frame_);
  if (!cached_) {
    render_drr(volume_, f, options_, image_);
    frame_ = f;
    have_ = true;
    ++renders_;
  }
  return image_;
}

std::vector<uint8_t> drr_display_gray8(const DrrImage& drr) {
  std::vector<float> exposed;
  exposed.reserve(drr.line_integral.size());
  for (float l : drr.line_integral)
    if (std::isfinite(l)) exposed.push_back(l);
  std::vector<uint8_t> out(drr.line_integral.size(), 0);
  if (exposed.empty()) return out;
  auto pct = [&](double p) {
    const size_t k = std::min(exposed.size() - 1, static_cast<size_t>(p * (exposed.size() - 1)));
    std::nth_element(exposed.begin(), exposed.begin() + static_cast<std::ptrdiff_t>(k), exposed.end());
    return static_cast<double>(exposed[k]);
  };
  const double lo = pct(0.005), hi = pct(0.995);
  const double span = hi > lo ? hi - lo : 1.0;
  for (size_t i = 0; i < out.size(); ++i) {
    const float l = drr.line_integral[i];
    if (!std::isfinite(l)) continue;
    out[i] = static_cast<uint8_t>(std::lround(255.0 * std::clamp((hi - l) / span, 0.0, 1.0)));
  }
  return out;
}

void write_pfm(const DrrImage& drr, const std::string& path) {
  AtomicOutput out{std::filesystem::path(path)};
  {
    std::ofstream f(out.temp_path(), std::ios::binary);
    f << "Pf\n" << drr.width << " " << drr.height << "\n-1\n";
    f.write(reinterpret_cast<const char*>(drr.line_integral.data()),
            static_cast<std::streamsize>(drr.line_integral.size() * sizeof(float)));
    if (!f) throw RuntimeError(path + ": cannot write the PFM image");
  }
  out.commit();
}

DrrImage read_pfm(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw InputError(path, "cannot open the PFM image");
  std::string magic;
  double scale = 0.0;
  DrrImage d;
  f >> magic >> d.width >> d.height >> scale;
  if (!f || magic != "Pf" || d.width <= 0 || d.height <= 0 || scale >= 0.0)
    throw InputError(path, "not a one-channel little-endian PFM (accepted: \"Pf\", width height, a negative scale)");
  f.get();  // the one whitespace character after the scale
  d.line_integral.resize(static_cast<size_t>(d.width) * d.height);
  f.read(reinterpret_cast<char*>(d.line_integral.data()), static_cast<std::streamsize>(d.line_integral.size() * sizeof(float)));
  if (!f) throw InputError(path, "truncated PFM: expected " + std::to_string(d.line_integral.size()) + " floats");
  return d;
}

}  // namespace vasculab
