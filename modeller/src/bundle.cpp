// The model bundle: signed distance of the lumen, openings, the manifest, load_bundle and the
// validator (bundle.h).
#include "vasculab/modeller/bundle.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <utility>

#include "vasculab/common/error.h"
#include "vasculab/common/hash.h"
#include "vasculab/common/progress.h"
#include "vasculab/modeller/contour.h"
#include "vasculab/modeller/image_io.h"
#include "vasculab/modeller/mesh_io.h"
#include "vasculab/modeller/mesh_repair.h"
#include "vasculab/modeller/tetra.h"

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;

namespace vasculab {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// ---- signed distance helpers -------------------------------------------------------------------

// closest point of triangle abc to p (Ericson, Real-Time Collision Detection 5.1.5)
Vec3 closest_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + ab * (d1 / (d1 - d3));
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + ac * (d2 / (d2 - d6));
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
  const double denom = 1.0 / (va + vb + vc);
  return a + ab * (vb * denom) + ac * (vc * denom);
}

// one axis of the exact squared distance transform with feature propagation (Felzenszwalb and
// Huttenlocher's lower envelope of parabolas f(q) + s2 (p - q)^2): d2/feat hold the values of the
// previous passes and receive this pass's
void envelope_pass(const ImageGeometry& g, int axis, double s2, std::vector<double>& d2, std::vector<int32_t>& feat) {
  const int64_t n = g.size[axis];
  const int64_t stride = axis == 0 ? 1 : axis == 1 ? g.size[0] : g.size[0] * g.size[1];
  const int a1 = axis == 0 ? 1 : 0, a2 = axis == 2 ? 1 : 2;
  std::vector<double> f(static_cast<size_t>(n)), z(static_cast<size_t>(n) + 1);
  std::vector<int32_t> fe(static_cast<size_t>(n));
  std::vector<int64_t> v(static_cast<size_t>(n));
  for (int64_t y = 0; y < g.size[a2]; ++y)
    for (int64_t x = 0; x < g.size[a1]; ++x) {
      int64_t ijk[3];
      ijk[axis] = 0;
      ijk[a1] = x;
      ijk[a2] = y;
      const size_t base = g.offset(ijk[0], ijk[1], ijk[2]);
      for (int64_t q = 0; q < n; ++q) {
        f[static_cast<size_t>(q)] = d2[base + static_cast<size_t>(q * stride)];
        fe[static_cast<size_t>(q)] = feat[base + static_cast<size_t>(q * stride)];
      }
      // the envelope over the finite parabolas only
      int64_t k = -1;
      for (int64_t q = 0; q < n; ++q) {
        if (!std::isfinite(f[static_cast<size_t>(q)])) continue;
        double s = -kInf;
        while (k >= 0) {
          const int64_t r = v[static_cast<size_t>(k)];
          s = ((f[static_cast<size_t>(q)] + s2 * double(q) * double(q)) - (f[static_cast<size_t>(r)] + s2 * double(r) * double(r))) /
              (2.0 * s2 * double(q - r));
          if (s > z[static_cast<size_t>(k)]) break;
          --k;
        }
        ++k;
        v[static_cast<size_t>(k)] = q;
        z[static_cast<size_t>(k)] = k == 0 ? -kInf : s;
        z[static_cast<size_t>(k) + 1] = kInf;
      }
      if (k < 0) continue;  // no site on this line yet: values stay infinite
      int64_t j = 0;
      for (int64_t p = 0; p < n; ++p) {
        while (z[static_cast<size_t>(j) + 1] < double(p)) ++j;
        const int64_t r = v[static_cast<size_t>(j)];
        const size_t o = base + static_cast<size_t>(p * stride);
        d2[o] = f[static_cast<size_t>(r)] + s2 * double(p - r) * double(p - r);
        feat[o] = fe[static_cast<size_t>(r)];
      }
    }
}

// ---- JSON helpers ------------------------------------------------------------------------------

std::string read_text(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string(), "cannot be read");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

Json parse_json_file(const fs::path& path) {
  const std::string text = read_text(path);
  try {
    return Json::parse(text);
  } catch (const Json::exception& e) {
    throw InputError(path.string(), std::string("is not valid JSON: ") + e.what());
  }
}

Json vec_json(const Vec3& v) { return Json::array({v.x(), v.y(), v.z()}); }

Vec3 get_vec3(const Json& j, const std::string& source, const std::string& field) {
  if (!j.is_array() || j.size() != 3 || !j[0].is_number() || !j[1].is_number() || !j[2].is_number())
    throw InputError(source, field + ": must be an array of three numbers");
  return Vec3(j[0].get<double>(), j[1].get<double>(), j[2].get<double>());
}

const Json& get_field(const Json& j, const std::string& key, const std::string& source, const std::string& path) {
  if (!j.is_object() || !j.contains(key)) throw InputError(source, path + "/" + key + ": is missing");
  return j[key];
}

std::string opt_string(const Json& j, const std::string& key, const std::string& source, const std::string& path) {
  if (!j.contains(key) || j[key].is_null()) return {};
  if (!j[key].is_string()) throw InputError(source, path + "/" + key + ": must be a string");
  return j[key].get<std::string>();
}

void require_lps_mm(const Json& j, const std::string& source) {
  if (!j.is_object()) throw InputError(source, "must hold a JSON object");
  const std::string frame = opt_string(j, "frame", source, ""), units = opt_string(j, "units", source, "");
  if (frame != "LPS") throw InputError(source, "/frame: is '" + frame + "'; only \"LPS\" is accepted");
  if (units != "mm") throw InputError(source, "/units: is '" + units + "'; only \"mm\" is accepted");
}

std::string short_hash(const std::string& h) { return h.size() > 12 ? h.substr(0, 12) + "..." : h; }

std::string fmt(double v, int precision = 3) {
  std::ostringstream s;
  s.precision(precision);
  s << v;
  return s.str();
}

std::string point_text(const Vec3& p) { return "(" + fmt(p.x(), 4) + ", " + fmt(p.y(), 4) + ", " + fmt(p.z(), 4) + ")"; }

// the manifest's header checks, shared by load_bundle and validate_bundle: (check, detail)
std::vector<std::pair<std::string, std::string>> header_problems(const BundleManifest& m) {
  std::vector<std::pair<std::string, std::string>> out;
  if (m.format != "vasculab-bundle")
    out.push_back({"format", "format is '" + m.format + "'; expected \"vasculab-bundle\""});
  if (m.format_version != 1)
    out.push_back({"format_version", "format_version " + std::to_string(m.format_version) +
                                         " is not supported; this vasculab reads format_version 1"});
  if (m.units != "mm") out.push_back({"units", "units are '" + m.units + "'; only \"mm\" is accepted"});
  if (m.frame != "LPS") out.push_back({"frame", "frame is '" + m.frame + "'; only \"LPS\" is accepted"});
  return out;
}

Image<uint8_t> as_mask(const AnyImage& image) {
  if (const auto* m = std::get_if<Image<uint8_t>>(&image)) return *m;
  return std::get<Image<uint8_t>>(convert_pixels(image, PixelType::UInt8));
}

Image<float> as_float(const AnyImage& image) {
  if (const auto* m = std::get_if<Image<float>>(&image)) return *m;
  return std::get<Image<float>>(convert_pixels(image, PixelType::Float32));
}

bool has_png_signature(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  char sig[8] = {};
  in.read(sig, 8);
  static const unsigned char png[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  return in.gcount() == 8 && std::equal(sig, sig + 8, reinterpret_cast<const char*>(png));
}

// trilinear sdf at an LPS point; outside the box of voxel centres, the value at its nearest point
// plus the distance (mm) to it. `to_index` is the inverse of D diag(spacing). No allocation.
double sample_sdf(const Image<float>& sdf, const Mat3& to_index, const Vec3& p_lps_mm, Vec3* gradient = nullptr) {
  const ImageGeometry& g = sdf.geometry;
  const Vec3 idx = to_index * (p_lps_mm - g.origin_mm);
  int64_t i0[3], i1[3];
  double f[3];
  Vec3 off_mm = Vec3::Zero();
  for (int a = 0; a < 3; ++a) {
    const double c = std::clamp(idx[a], 0.0, double(g.size[a] - 1));
    off_mm[a] = (idx[a] - c) * g.spacing_mm[a];
    i0[a] = std::min<int64_t>(static_cast<int64_t>(std::floor(c)), std::max<int64_t>(g.size[a] - 2, 0));
    i1[a] = std::min<int64_t>(i0[a] + 1, g.size[a] - 1);
    f[a] = c - double(i0[a]);
  }
  double v = 0.0;
  Vec3 dv_didx = Vec3::Zero();
  for (int corner = 0; corner < 8; ++corner) {
    const int b[3] = {corner & 1, (corner >> 1) & 1, (corner >> 2) & 1};
    double w[3], dw[3];
    for (int a = 0; a < 3; ++a) {
      w[a] = b[a] ? f[a] : 1.0 - f[a];
      dw[a] = (i1[a] == i0[a]) ? 0.0 : (b[a] ? 1.0 : -1.0);
    }
    const double c = double(sdf.at(b[0] ? i1[0] : i0[0], b[1] ? i1[1] : i0[1], b[2] ? i1[2] : i0[2]));
    v += w[0] * w[1] * w[2] * c;
    if (gradient) {
      dv_didx[0] += dw[0] * w[1] * w[2] * c;
      dv_didx[1] += w[0] * dw[1] * w[2] * c;
      dv_didx[2] += w[0] * w[1] * dw[2] * c;
    }
  }
  const double outside = off_mm.norm();
  if (gradient) {
    // along an axis where the point is beyond the box, the value grows with the distance to it
    for (int a = 0; a < 3; ++a)
      if (off_mm[a] != 0.0) dv_didx[a] = off_mm[a] / outside * g.spacing_mm[a];
    *gradient = to_index.transpose() * dv_didx;
  }
  return v + outside;
}

}  // namespace

// ---- signed distance -----------------------------------------------------------------------------

Image<float> lumen_signed_distance_mm(const Image<uint8_t>& mask) {
  const ImageGeometry& g = mask.geometry;
  const size_t n = g.voxel_count();
  if (n == 0 || mask.voxels.size() != n) throw InputError("mask", "is empty (no voxels)");
  if (n > static_cast<size_t>(std::numeric_limits<int32_t>::max()))
    throw InputError("mask", "has " + std::to_string(n) + " voxels; at most 2^31 - 1 are supported");
  size_t inside = 0;
  for (uint8_t v : mask.voxels) inside += v != 0;
  if (inside == 0) throw InputError("mask", "has no lumen voxel (every voxel is 0): there is no wall to measure to");
  if (inside == n)
    throw InputError("mask", "has no outside voxel (every voxel is lumen): the wall would lie only beyond the image border");

  // the wall as marching cubes draws it, in "scaled index" space: (i s0, j s1, k s2), where
  // distances are millimetres because the direction matrix is orthonormal
  const SurfaceMesh wall = contour_mask(mask, true);
  const Vec3 s = g.spacing_mm;
  std::vector<Vec3> tv(wall.vertices_mm.size());
  for (size_t v = 0; v < tv.size(); ++v) tv[v] = g.physical_to_index(wall.vertices_mm[v]).cwiseProduct(s);
  // triangles bucketed by the padded-grid cube holding their centroid (cube c spans index c..c+1)
  const int64_t cx = g.size[0] + 1, cy = g.size[1] + 1;
  auto cube_key = [&](int64_t i, int64_t j, int64_t k) { return (i + 1) + cx * ((j + 1) + cy * (k + 1)); };
  // (compressed rows: the triangles of cube key c are cube_tris[cube_start[c] .. cube_start[c+1]))
  const size_t cubes = static_cast<size_t>(cx) * static_cast<size_t>(cy) * static_cast<size_t>(g.size[2] + 1);
  std::vector<int64_t> tri_cube(wall.triangles.size());
  std::vector<int32_t> cube_start(cubes + 1, 0), cube_tris(wall.triangles.size());
  for (size_t t = 0; t < wall.triangles.size(); ++t) {
    const auto& tri = wall.triangles[t];
    const Vec3 c = (tv[tri[0]] + tv[tri[1]] + tv[tri[2]]).cwiseQuotient(3.0 * s);
    int64_t ijk[3];
    for (int a = 0; a < 3; ++a) ijk[a] = std::clamp<int64_t>(static_cast<int64_t>(std::floor(c[a])), -1, g.size[a] - 1);
    tri_cube[t] = cube_key(ijk[0], ijk[1], ijk[2]);
    ++cube_start[static_cast<size_t>(tri_cube[t]) + 1];
  }
  for (size_t c = 0; c < cubes; ++c) cube_start[c + 1] += cube_start[c];
  {
    std::vector<int32_t> fill(cube_start.begin(), cube_start.end() - 1);
    for (size_t t = 0; t < wall.triangles.size(); ++t) cube_tris[static_cast<size_t>(fill[static_cast<size_t>(tri_cube[t])]++)] = static_cast<int32_t>(t);
  }

  auto inside_at = [&](int64_t i, int64_t j, int64_t k) { return g.contains(i, j, k) && mask.at(i, j, k) != 0; };
  // band: voxels with a 26-neighbour of the other label (beyond the border counts as outside);
  // each gets the exact distance to the wall triangles within sqrt(3) largest spacings
  const double reach = std::sqrt(3.0) * s.maxCoeff() * (1.0 + 1e-9);
  int64_t span[3];
  for (int a = 0; a < 3; ++a) span[a] = static_cast<int64_t>(std::ceil(reach / s[a]));
  std::vector<double> d2(n, kInf);
  std::vector<int32_t> feat(n, -1);
  std::vector<Vec3> near_point;  // per band voxel: its nearest wall point (scaled index space)
  std::vector<float> band_dist;
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const bool in = mask.at(i, j, k) != 0;
        bool band = false;
        for (int dk = -1; dk <= 1 && !band; ++dk)
          for (int dj = -1; dj <= 1 && !band; ++dj)
            for (int di = -1; di <= 1 && !band; ++di) band = inside_at(i + di, j + dj, k + dk) != in;
        if (!band) continue;
        const Vec3 p = Vec3(double(i), double(j), double(k)).cwiseProduct(s);
        double best = kInf;
        Vec3 best_point = p;
        const int64_t c0[3] = {i, j, k};
        int64_t lo[3], hi[3];
        for (int a = 0; a < 3; ++a) {
          lo[a] = std::max<int64_t>(-1, c0[a] - span[a]);
          hi[a] = std::min<int64_t>(g.size[a] - 1, c0[a] + span[a]);
        }
        for (int64_t ck = lo[2]; ck <= hi[2]; ++ck)
          for (int64_t cj = lo[1]; cj <= hi[1]; ++cj)
            for (int64_t ci = lo[0]; ci <= hi[0]; ++ci) {
              const int64_t key = cube_key(ci, cj, ck);
              for (int32_t n = cube_start[static_cast<size_t>(key)]; n < cube_start[static_cast<size_t>(key) + 1]; ++n) {
                const auto& tri = wall.triangles[static_cast<size_t>(cube_tris[static_cast<size_t>(n)])];
                const Vec3 q = closest_on_triangle(p, tv[tri[0]], tv[tri[1]], tv[tri[2]]);
                const double d = (q - p).squaredNorm();
                if (d < best) best = d, best_point = q;
              }
            }
        if (!std::isfinite(best)) {
          // cannot happen for a marching-cubes wall; keep the sign with half a voxel
          best = 0.25 * s.minCoeff() * s.minCoeff();
          best_point = p + Vec3(0.5 * s.minCoeff(), 0, 0);
        }
        const size_t o = g.offset(i, j, k);
        d2[o] = 0.0;
        feat[o] = static_cast<int32_t>(near_point.size());
        near_point.push_back(best_point);
        band_dist.push_back(static_cast<float>(std::sqrt(best)));
      }

  // everything else: the wall point of the nearest band voxel (exact feature transform)
  for (int a = 0; a < 3; ++a) envelope_pass(g, a, s[a] * s[a], d2, feat);
  // the nearest band voxel's wall point is not always the nearest wall point (up to ~0.3 voxel off
  // far out); a forward and a backward sweep let each voxel take a 26-neighbour's wall point
  // when nearer, which brings the far field within about 0.2 voxel of the exact distance
  auto relax = [&](int64_t i, int64_t j, int64_t k) {
    const size_t o = g.offset(i, j, k);
    if (d2[o] == 0.0) return;  // band voxels keep their exact distance
    const Vec3 p(double(i) * s[0], double(j) * s[1], double(k) * s[2]);
    double best = (near_point[static_cast<size_t>(feat[o])] - p).squaredNorm();
    for (int dk = -1; dk <= 1; ++dk)
      for (int dj = -1; dj <= 1; ++dj)
        for (int di = -1; di <= 1; ++di) {
          if (!g.contains(i + di, j + dj, k + dk)) continue;
          const int32_t f = feat[g.offset(i + di, j + dj, k + dk)];
          if (f == feat[o]) continue;
          const double d = (near_point[static_cast<size_t>(f)] - p).squaredNorm();
          if (d < best) best = d, feat[o] = f;
        }
  };
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) relax(i, j, k);
  for (int64_t k = g.size[2] - 1; k >= 0; --k)
    for (int64_t j = g.size[1] - 1; j >= 0; --j)
      for (int64_t i = g.size[0] - 1; i >= 0; --i) relax(i, j, k);
  Image<float> out(g, 0.0f);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const size_t o = g.offset(i, j, k);
        const int32_t f = feat[o];
        VASCULAB_DEMAND(f >= 0, "every voxel has a nearest band voxel");
        float d;
        if (d2[o] == 0.0) {
          d = band_dist[static_cast<size_t>(f)];
        } else {
          const Vec3 p = Vec3(double(i), double(j), double(k)).cwiseProduct(s);
          d = static_cast<float>((near_point[static_cast<size_t>(f)] - p).norm());
        }
        out.voxels[o] = mask.voxels[o] != 0 ? -d : d;
      }
  return out;
}

// ---- openings ------------------------------------------------------------------------------------

std::vector<BundleOpening> bundle_openings(const SurfaceMesh& open, const Centreline& centreline) {
  struct End {
    Vec3 p;
    std::string name, branch;
  };
  std::vector<int> degree(centreline.nodes.size(), 0);
  for (const auto& e : centreline.edges) ++degree[static_cast<size_t>(e[0])], ++degree[static_cast<size_t>(e[1])];
  std::vector<End> ends;
  for (size_t b = 0; b < centreline.branches.size(); ++b) {
    const auto& br = centreline.branches[b];
    if (br.nodes.size() < 2) continue;
    const std::string base = br.name.empty() ? "branch" + std::to_string(b) : br.name;
    const auto first = static_cast<size_t>(br.nodes.front()), last = static_cast<size_t>(br.nodes.back());
    if (degree[first] == 1) ends.push_back({centreline.nodes[first].position_mm, base + "_inlet", base});
    if (degree[last] == 1 && last != first) ends.push_back({centreline.nodes[last].position_mm, base + "_outlet", base});
  }
  std::vector<BundleOpening> out;
  const auto loops = mesh_boundary_loops(open);
  for (size_t k = 0; k < loops.size(); ++k) {
    const SurfaceOpening so = opening_of_loop(open, loops[k]);
    BundleOpening o;
    static_cast<SurfaceOpening&>(o) = so;
    o.radius_mm = std::sqrt(so.area_mm2 / M_PI);
    double best = kInf;
    const End* nearest = nullptr;
    for (const End& e : ends) {
      const double d = (e.p - o.centre_mm).norm();
      if (d < best) best = d, nearest = &e;
    }
    if (nearest && best <= 2.0 * o.radius_mm) {
      o.name = nearest->name;
      o.branch = nearest->branch;
    } else {
      o.name = "opening_" + std::to_string(k);
    }
    out.push_back(std::move(o));
  }
  return out;
}

std::string openings_json(const std::vector<BundleOpening>& openings) {
  Json list = Json::array();
  for (const BundleOpening& o : openings)
    list.push_back({{"name", o.name},
                    {"centre_mm", vec_json(o.centre_mm)},
                    {"normal", vec_json(o.normal)},
                    {"radius_mm", o.radius_mm},
                    {"area_mm2", o.area_mm2},
                    {"branch", o.branch}});
  const Json doc = {{"frame", "LPS"}, {"units", "mm"}, {"openings", list}};
  return doc.dump(2) + "\n";
}

std::vector<BundleOpening> read_openings_json(const fs::path& path) {
  const std::string src = path.string();
  const Json j = parse_json_file(path);
  require_lps_mm(j, src);
  const Json& list = get_field(j, "openings", src, "");
  if (!list.is_array()) throw InputError(src, "/openings: must be an array");
  std::vector<BundleOpening> out;
  for (size_t k = 0; k < list.size(); ++k) {
    const std::string at = "/openings/" + std::to_string(k);
    const Json& e = list[k];
    if (!e.is_object()) throw InputError(src, at + ": must be an object");
    BundleOpening o;
    o.name = opt_string(e, "name", src, at);
    if (o.name.empty()) throw InputError(src, at + "/name: is missing or empty");
    o.branch = opt_string(e, "branch", src, at);
    o.centre_mm = get_vec3(get_field(e, "centre_mm", src, at), src, at + "/centre_mm");
    o.normal = get_vec3(get_field(e, "normal", src, at), src, at + "/normal");
    for (const char* key : {"radius_mm", "area_mm2"}) {
      const Json& v = get_field(e, key, src, at);
      if (!v.is_number()) throw InputError(src, at + "/" + key + ": must be a number");
      (std::string(key) == "radius_mm" ? o.radius_mm : o.area_mm2) = v.get<double>();
    }
    out.push_back(std::move(o));
  }
  return out;
}

std::vector<Landmark> read_landmarks_json(const fs::path& path) {
  const std::string src = path.string();
  const Json j = parse_json_file(path);
  require_lps_mm(j, src);
  std::vector<Landmark> out;
  if (!j.contains("landmarks")) return out;
  const Json& lm = j["landmarks"];
  if (!lm.is_object()) throw InputError(src, "/landmarks: must be an object of name: [x, y, z]");
  for (const auto& [name, v] : lm.items()) out.push_back({name, get_vec3(v, src, "/landmarks/" + name)});
  return out;
}

// ---- manifest ------------------------------------------------------------------------------------

const std::vector<std::string>& bundle_artefact_names() {
  static const std::vector<std::string> names{"lumen.mha",       "lumen_sdf.mha", "surface.vtp",
                                              "surface_open.vtp", "centreline.vtp", "wall.vtu",
                                              "openings.json",   "landmarks.json", "preview.png"};
  return names;
}

BundleManifest parse_bundle_manifest(const std::string& text, const std::string& source) {
  Json j;
  try {
    j = Json::parse(text);
  } catch (const Json::exception& e) {
    throw InputError(source, std::string("is not valid JSON: ") + e.what());
  }
  if (!j.is_object()) throw InputError(source, "must hold a JSON object");
  BundleManifest m;
  m.json = text;
  m.format = opt_string(j, "format", source, "");
  if (j.contains("format_version")) {
    if (!j["format_version"].is_number_integer()) throw InputError(source, "/format_version: must be an integer");
    m.format_version = j["format_version"].get<int>();
  }
  m.units = opt_string(j, "units", source, "");
  m.frame = opt_string(j, "frame", source, "");
  m.created_by = opt_string(j, "created_by", source, "");
  if (j.contains("source") && !j["source"].is_null()) {
    const Json& s = j["source"];
    if (!s.is_object()) throw InputError(source, "/source: must be an object");
    m.source_kind = opt_string(s, "kind", source, "/source");
    m.source_path_name = opt_string(s, "path_name", source, "/source");
    m.source_content_sha256 = opt_string(s, "content_sha256", source, "/source");
    if (s.contains("geometry") && s["geometry"].is_object()) {
      const Json& g = s["geometry"];
      const std::string at = "/source/geometry";
      const Json& size = get_field(g, "size", source, at);
      if (!size.is_array() || size.size() != 3) throw InputError(source, at + "/size: must be three integers");
      for (int a = 0; a < 3; ++a) {
        if (!size[a].is_number_integer()) throw InputError(source, at + "/size: must be three integers");
        m.source_geometry.size[a] = size[a].get<int64_t>();
      }
      m.source_geometry.spacing_mm = get_vec3(get_field(g, "spacing_mm", source, at), source, at + "/spacing_mm");
      m.source_geometry.origin_mm = get_vec3(get_field(g, "origin_mm", source, at), source, at + "/origin_mm");
      if (g.contains("direction")) {
        const Json& d = g["direction"];
        if (!d.is_array() || d.size() != 9) throw InputError(source, at + "/direction: must be nine numbers, row-major");
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c) {
            if (!d[3 * r + c].is_number()) throw InputError(source, at + "/direction: must be nine numbers, row-major");
            m.source_geometry.direction(r, c) = d[3 * r + c].get<double>();
          }
      }
      m.has_source_geometry = true;
    }
  }
  if (j.contains("steps")) {
    const Json& steps = j["steps"];
    if (!steps.is_array()) throw InputError(source, "/steps: must be an array");
    for (size_t k = 0; k < steps.size(); ++k) {
      const std::string at = "/steps/" + std::to_string(k);
      const Json& e = steps[k];
      if (!e.is_object()) throw InputError(source, at + ": must be an object");
      BundleStep st;
      st.id = opt_string(e, "id", source, at);
      st.tool = opt_string(e, "tool", source, at);
      st.tool_version = opt_string(e, "tool_version", source, at);
      st.key = opt_string(e, "key", source, at);
      if (e.contains("seconds")) {
        if (!e["seconds"].is_number()) throw InputError(source, at + "/seconds: must be a number");
        st.seconds = e["seconds"].get<double>();
      }
      if (e.contains("cached")) {
        if (!e["cached"].is_boolean()) throw InputError(source, at + "/cached: must be true or false");
        st.cached = e["cached"].get<bool>();
      }
      m.steps.push_back(std::move(st));
    }
  }
  if (j.contains("artefacts")) {
    const Json& arts = j["artefacts"];
    if (!arts.is_object()) throw InputError(source, "/artefacts: must be an object of file: {sha256, bytes}");
    for (const auto& [name, a] : arts.items()) {
      const std::string at = "/artefacts/" + name;
      if (!a.is_object()) throw InputError(source, at + ": must be an object {sha256, bytes}");
      BundleArtefact art;
      art.sha256 = opt_string(a, "sha256", source, at);
      if (a.contains("bytes")) {
        if (!a["bytes"].is_number_unsigned() && !a["bytes"].is_number_integer())
          throw InputError(source, at + "/bytes: must be a whole number");
        art.bytes = a["bytes"].get<uint64_t>();
      }
      m.artefacts[name] = std::move(art);
    }
  }
  return m;
}

// ---- the model -----------------------------------------------------------------------------------

struct VesselModel::Data {
  fs::path path;
  BundleManifest manifest;
  Image<uint8_t> lumen;
  Image<float> sdf;
  SurfaceMesh surface, surface_open;
  Centreline centreline;
  TetMesh wall;
  std::vector<BundleOpening> openings;
  std::vector<Landmark> landmarks;
  Mat3 physical_to_index = Mat3::Identity();  // inverse of D diag(spacing)
  SurfaceIndex surface_index;                 // of `surface`
};

VesselModel::VesselModel() : data_(std::make_shared<const Data>()) {}

const BundleManifest& VesselModel::manifest() const { return data_->manifest; }
const Image<uint8_t>& VesselModel::lumen() const { return data_->lumen; }
const Image<float>& VesselModel::lumen_sdf() const { return data_->sdf; }
const SurfaceMesh& VesselModel::surface() const { return data_->surface; }
const SurfaceMesh& VesselModel::surface_open() const { return data_->surface_open; }
const Centreline& VesselModel::centreline() const { return data_->centreline; }
const TetMesh& VesselModel::wall() const { return data_->wall; }
const std::vector<BundleOpening>& VesselModel::openings() const { return data_->openings; }
const std::vector<Landmark>& VesselModel::landmarks() const { return data_->landmarks; }
const fs::path& VesselModel::path() const { return data_->path; }

double VesselModel::sdf_mm(const Vec3& p_lps_mm) const {
  if (data_->sdf.voxels.empty()) return kInf;
  return sample_sdf(data_->sdf, data_->physical_to_index, p_lps_mm);
}

double VesselModel::sdf_mm(const Vec3& p_lps_mm, Vec3& gradient) const {
  if (data_->sdf.voxels.empty()) {
    gradient.setZero();
    return kInf;
  }
  return sample_sdf(data_->sdf, data_->physical_to_index, p_lps_mm, &gradient);
}

bool VesselModel::has_lumen() const { return !data_->sdf.voxels.empty(); }

bool VesselModel::has_surface() const { return !data_->surface_index.empty(); }

bool VesselModel::closest_on_surface(const Vec3& p_lps_mm, double max_distance_mm, SurfaceHit& hit, int hint_triangle) const {
  return data_->surface_index.closest(p_lps_mm, max_distance_mm, hit, hint_triangle);
}

namespace {

// a model's data holding only the lumen of `sdf_mm` and its mask
std::shared_ptr<VesselModel::Data> data_from_sdf(Image<float> sdf_mm) {
  const size_t n = sdf_mm.geometry.voxel_count();
  if (n == 0 || sdf_mm.voxels.size() != n)
    throw InputError("signed distance", "has " + std::to_string(sdf_mm.voxels.size()) + " voxels for a grid of " +
                                            std::to_string(n) + ": accepted a non-empty image");
  auto data = std::make_shared<VesselModel::Data>();
  data->lumen.geometry = sdf_mm.geometry;
  data->lumen.voxels.resize(n);
  for (size_t i = 0; i < n; ++i) data->lumen.voxels[i] = sdf_mm.voxels[i] < 0.0f ? 1 : 0;
  data->physical_to_index = sdf_mm.geometry.index_to_physical_matrix().inverse();
  data->sdf = std::move(sdf_mm);
  return data;
}

}  // namespace

VesselModel vessel_model_from_sdf(Image<float> sdf_mm) {
  VesselModel model;
  model.data_ = data_from_sdf(std::move(sdf_mm));
  return model;
}

VesselModel vessel_model_from_sdf(Image<float> sdf_mm, SurfaceMesh surface) {
  auto data = data_from_sdf(std::move(sdf_mm));
  if (surface.triangles.empty())
    throw InputError("surface", "has no triangles (" + std::to_string(surface.vertices_mm.size()) +
                                    " vertices): accepted a closed surface with at least one triangle");
  data->surface_index = SurfaceIndex(surface);
  data->surface = std::move(surface);
  VesselModel model;
  model.data_ = std::move(data);
  return model;
}

VesselModel load_bundle(const fs::path& dir) {
  if (!fs::is_directory(dir)) throw InputError(dir.string(), "is not a folder: a bundle is a folder with manifest.json");
  const fs::path mpath = dir / "manifest.json";
  if (!fs::exists(mpath)) throw InputError(mpath.string(), "is missing: not a bundle folder");
  auto data = std::make_shared<VesselModel::Data>();
  data->path = dir;
  data->manifest = parse_bundle_manifest(read_text(mpath), mpath.string());
  const auto header = header_problems(data->manifest);
  if (!header.empty()) throw InputError(mpath.string(), header.front().second);
  for (const std::string& name : bundle_artefact_names()) {
    const fs::path p = dir / name;
    const auto it = data->manifest.artefacts.find(name);
    if (it == data->manifest.artefacts.end())
      throw InputError(p.string(), "is not listed in manifest.json's artefacts");
    if (!fs::exists(p)) throw InputError(p.string(), "is missing (manifest.json lists it)");
    const std::string h = sha256_file(p);
    if (h != it->second.sha256)
      throw InputError(p.string(), "sha256 " + short_hash(h) + " differs from manifest.json's " + short_hash(it->second.sha256) +
                                       ": the file changed after the bundle was built");
  }
  data->lumen = as_mask(read_image(dir / "lumen.mha"));
  data->sdf = as_float(read_image(dir / "lumen_sdf.mha"));
  if (!data->sdf.geometry.same_grid(data->lumen.geometry, 1e-4))
    throw InputError((dir / "lumen_sdf.mha").string(), "is not on lumen.mha's grid (size, spacing, origin and direction must match)");
  data->surface = read_surface(dir / "surface.vtp");
  data->surface_open = read_surface(dir / "surface_open.vtp");
  data->centreline = read_centreline(dir / "centreline.vtp");
  data->wall = read_tet_mesh(dir / "wall.vtu");
  data->openings = read_openings_json(dir / "openings.json");
  data->landmarks = read_landmarks_json(dir / "landmarks.json");
  data->physical_to_index = data->sdf.geometry.index_to_physical_matrix().inverse();
  // the closed surface, indexed for exact contact
  try {
    data->surface_index = SurfaceIndex(data->surface);
  } catch (const InputError& e) {
    throw InputError((dir / "surface.vtp").string(), e.detail());
  }
  VesselModel model;
  model.data_ = std::move(data);
  return model;
}

// ---- validation ----------------------------------------------------------------------------------

std::vector<BundleIssue> validate_bundle(const fs::path& dir, Progress* progress) {
  Progress& pr = progress ? *progress : Progress::none();
  std::vector<BundleIssue> issues;
  auto add = [&](const std::string& file, const std::string& check, const std::string& detail) {
    issues.push_back({file, check, detail});
  };
  if (!fs::is_directory(dir)) {
    add(dir.string(), "present", "is not a folder");
    return issues;
  }
  pr.begin("validating bundle");
  // manifest
  std::optional<BundleManifest> manifest;
  if (!fs::exists(dir / "manifest.json")) {
    add("manifest.json", "present", "is missing");
  } else {
    try {
      manifest = parse_bundle_manifest(read_text(dir / "manifest.json"), "manifest.json");
      for (const auto& [check, detail] : header_problems(*manifest)) add("manifest.json", check, detail);
    } catch (const InputError& e) {
      add("manifest.json", "parse", e.detail());
    }
  }
  // presence and hashes: the nine, and anything else the manifest lists
  std::vector<std::string> names = bundle_artefact_names();
  if (manifest)
    for (const auto& [name, a] : manifest->artefacts)
      if (std::find(names.begin(), names.end(), name) == names.end()) names.push_back(name);
  std::map<std::string, bool> present;
  for (const std::string& name : names) {
    const fs::path p = dir / name;
    present[name] = fs::is_regular_file(p);
    const bool listed = manifest && manifest->artefacts.count(name);
    if (manifest && !listed) add(name, "listed", "is not listed in manifest.json's artefacts");
    if (!present[name]) {
      add(name, "present", "is missing");
      continue;
    }
    if (!listed) continue;
    const BundleArtefact& a = manifest->artefacts.at(name);
    const std::string h = sha256_file(p);
    if (h != a.sha256) {
      const uint64_t bytes = fs::file_size(p);
      add(name, "sha256",
          "content hash " + short_hash(h) + " differs from the manifest's " + short_hash(a.sha256) +
              (bytes != a.bytes ? " (" + std::to_string(bytes) + " bytes, listed " + std::to_string(a.bytes) + ")" : std::string()));
    }
  }
  pr.update(0.2);

  // content: each file read once; a read failure is reported and its checks skipped
  auto readable = [&](const std::string& name, auto&& read) -> bool {
    if (!present[name]) return false;
    try {
      read(dir / name);
      return true;
    } catch (const std::exception& e) {
      add(name, "readable", e.what());
      return false;
    }
  };
  Image<uint8_t> lumen;
  Image<float> sdf;
  const bool have_lumen = readable("lumen.mha", [&](const fs::path& p) {
    const AnyImage im = read_image(p);
    if (pixel_type_of(im) != PixelType::UInt8)
      add("lumen.mha", "type", std::string("voxels are ") + pixel_type_name(pixel_type_of(im)) + "; expected uint8 (1 inside)");
    lumen = as_mask(im);
  });
  bool have_sdf = readable("lumen_sdf.mha", [&](const fs::path& p) {
    const AnyImage im = read_image(p);
    if (pixel_type_of(im) != PixelType::Float32)
      add("lumen_sdf.mha", "type", std::string("voxels are ") + pixel_type_name(pixel_type_of(im)) + "; expected float32 (mm)");
    sdf = as_float(im);
  });
  if (have_lumen && have_sdf) {
    if (!sdf.geometry.same_grid(lumen.geometry, 1e-4)) {
      add("lumen_sdf.mha", "grid", "is not on lumen.mha's grid (size, spacing, origin and direction must match)");
      have_sdf = false;
    } else {
      size_t in_pos = 0, out_neg = 0;
      for (size_t o = 0; o < lumen.voxels.size(); ++o) {
        if (lumen.voxels[o] != 0 && sdf.voxels[o] > 0.0f) ++in_pos;
        if (lumen.voxels[o] == 0 && sdf.voxels[o] < 0.0f) ++out_neg;
      }
      if (in_pos + out_neg > 0)
        add("lumen_sdf.mha", "sign",
            std::to_string(in_pos) + " lumen voxels have sdf > 0 and " + std::to_string(out_neg) +
                " outside voxels sdf < 0 (of " + std::to_string(lumen.voxels.size()) + "); it must be negative inside");
    }
  }
  pr.update(0.4);

  readable("surface.vtp", [&](const fs::path& p) {
    const SurfaceMesh s = read_surface(p);
    MeshCheckOptions o;
    o.self_intersections = false;
    const MeshCheck c = check_surface(s, o);
    if (!c.closed)
      add("surface.vtp", "closed", std::to_string(c.boundary_edges) + " boundary edges in " + std::to_string(c.boundary_loops) +
                                       " loops; the lumen surface must be closed");
    if (!c.manifold)
      add("surface.vtp", "manifold", std::to_string(c.nonmanifold_edges) + " non-manifold edges, " +
                                         std::to_string(c.nonmanifold_vertices) + " non-manifold vertices");
    if (!c.outward)
      add("surface.vtp", "outward", c.orientation_consistent
                                        ? "signed volume " + fmt(c.volume_mm3) + " mm3: some closed component faces inward"
                                        : std::to_string(c.inconsistent_edges) + " edges with inconsistent orientation");
  });
  SurfaceMesh open;
  const bool have_open = readable("surface_open.vtp", [&](const fs::path& p) {
    open = read_surface(p);
    if (mesh_boundary_loops(open).empty()) add("surface_open.vtp", "open", "has no boundary loop: it is not clipped at any opening");
  });
  pr.update(0.6);

  readable("centreline.vtp", [&](const fs::path& p) {
    const Centreline c = read_centreline(p);
    if (!have_lumen) return;
    const ImageGeometry& g = lumen.geometry;
    const double half_voxel = 0.5 * g.spacing_mm.maxCoeff();
    const Mat3 to_index = g.index_to_physical_matrix().inverse();
    size_t outside = 0;
    Vec3 first = Vec3::Zero();
    for (const auto& node : c.nodes) {
      const Vec3 idx = to_index * (node.position_mm - g.origin_mm);
      const int64_t i = std::llround(idx.x()), j = std::llround(idx.y()), k = std::llround(idx.z());
      bool in = g.contains(i, j, k) && lumen.at(i, j, k) != 0;
      // just outside the voxel's mask but within half a voxel of the wall by the sdf
      if (!in && have_sdf && g.contains(i, j, k)) in = sample_sdf(sdf, to_index, node.position_mm) < half_voxel;
      if (!in) {
        if (outside == 0) first = node.position_mm;
        ++outside;
      }
    }
    if (outside > 0)
      add("centreline.vtp", "inside", std::to_string(outside) + " of " + std::to_string(c.nodes.size()) +
                                          " points lie outside the lumen (first at " + point_text(first) + " mm)");
  });
  pr.update(0.75);

  readable("wall.vtu", [&](const fs::path& p) {
    const TetMesh m = read_tet_mesh(p);
    if (m.tetrahedra.empty()) {
      add("wall.vtu", "tetrahedra", "has no tetrahedron");
      return;
    }
    const TetQuality q = tet_quality(m);
    if (q.inverted > 0)
      add("wall.vtu", "inverted", std::to_string(q.inverted) + " of " + std::to_string(q.tetrahedra) + " tetrahedra are inverted or flat");
    if (std::find(m.region.begin(), m.region.end(), int32_t{kRegionWall}) == m.region.end())
      add("wall.vtu", "regions", "has no wall region (label " + std::to_string(kRegionWall) + ")");
  });
  readable("openings.json", [&](const fs::path& p) {
    const auto openings = read_openings_json(p);
    if (!have_open) return;
    std::vector<SurfaceOpening> loops;
    for (const auto& loop : mesh_boundary_loops(open)) loops.push_back(opening_of_loop(open, loop));
    for (const BundleOpening& o : openings) {
      double best = kInf, best_angle = 180.0;
      bool ok = false;
      for (const SurfaceOpening& l : loops) {
        const double d = (l.centre_mm - o.centre_mm).norm();
        const double cosang = o.normal.norm() > 0 ? std::clamp(l.normal.dot(o.normal.normalized()), -1.0, 1.0) : -1.0;
        const double angle = std::acos(cosang) * 180.0 / M_PI;
        if (d <= 0.5 && angle <= 10.0) ok = true;
        if (d < best) best = d, best_angle = angle;
      }
      if (!ok)
        add("openings.json", "on-surface",
            "opening '" + o.name + "' at " + point_text(o.centre_mm) + " mm is not on surface_open.vtp: " +
                (loops.empty() ? std::string("it has no boundary loop")
                               : "the nearest boundary loop's centre is " + fmt(best) + " mm away (at most 0.5) and its normal " +
                                     fmt(best_angle) + " degrees off (at most 10)"));
    }
  });
  readable("landmarks.json", [&](const fs::path& p) { (void)read_landmarks_json(p); });
  if (present["preview.png"] && !has_png_signature(dir / "preview.png"))
    add("preview.png", "png", "does not start with the PNG signature");
  pr.end();
  return issues;
}

}  // namespace vasculab
