// C-arm poses resolved to a source point and detector axes (carm.h).
#include "vasculab/simulator/carm.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>

#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"

namespace vasculab {

namespace {

constexpr double kPi = 3.14159265358979323846;
double rad(double deg) { return deg * kPi / 180.0; }

bool finite3(const Vec3& v) { return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z()); }

std::string vec_text(const Vec3& v) {
  return format_number(v.x()) + "," + format_number(v.y()) + "," + format_number(v.z());
}

void require_range(const char* option, double v, double lo, double hi, const std::string& accepted) {
  if (!(std::isfinite(v) && v >= lo && v <= hi)) throw InputError(option, format_number(v) + " is out of range: accepted " + accepted);
}

}  // namespace

void validate(const CArmGeometry& g) {
  if (!(std::isfinite(g.sad_mm) && g.sad_mm > 0.0)) throw InputError("--sad", format_number(g.sad_mm) + " is not a distance: accepted > 0 mm");
  if (!(std::isfinite(g.sid_mm) && g.sid_mm > g.sad_mm))
    throw InputError("--sid", format_number(g.sid_mm) + " mm: the source-image distance must exceed the SAD (" +
                                  format_number(g.sad_mm) + " mm)");
  for (int a = 0; a < 2; ++a) {
    if (g.detector_px[a] < 1 || g.detector_px[a] > 16384)
      throw InputError("--detector-pixels", std::to_string(g.detector_px[a]) + " pixels: accepted 1 to 16384 per side");
    if (!(std::isfinite(g.detector_mm[a]) && g.detector_mm[a] > 0.0))
      throw InputError("--detector-mm", format_number(g.detector_mm[a]) + " mm: accepted > 0 per side");
  }
  require_range("--lao", g.lao_deg, -180.0, 180.0, "-180 to 180 degrees (negative: RAO)");
  require_range("--cranial", g.cranial_deg, -90.0, 90.0, "-90 to 90 degrees (negative: caudal)");
  require_range("--rotation", g.rotation_deg, -360.0, 360.0, "-360 to 360 degrees");
  require_range("--zoom", g.zoom, 1.0, 100.0, "a magnification of 1 to 100");
  if (!finite3(g.isocentre_mm)) throw InputError("--isocenter", vec_text(g.isocentre_mm) + " is not a finite point");
  if (!finite3(g.table_mm)) throw InputError("--table", vec_text(g.table_mm) + " is not a finite offset");
  const auto& c = g.collimation_px;
  if (c != std::array<int, 4>{{0, 0, 0, 0}}) {
    if (c[0] < 0 || c[1] < 0 || c[0] >= c[2] || c[1] >= c[3] || c[2] > g.detector_px[0] || c[3] > g.detector_px[1])
      throw InputError("--collimation", std::to_string(c[0]) + "," + std::to_string(c[1]) + "," + std::to_string(c[2]) + "," +
                                            std::to_string(c[3]) + ": accepted u0,v0,u1,v1 with 0 <= u0 < u1 <= " +
                                            std::to_string(g.detector_px[0]) + " and 0 <= v0 < v1 <= " +
                                            std::to_string(g.detector_px[1]) + " (pixels)");
  }
  if (g.use_normal) {
    if (!finite3(g.normal) || g.normal.norm() < 1e-12) throw InputError("--normal", vec_text(g.normal) + " is not a direction");
    if (!finite3(g.vup) || g.vup.norm() < 1e-12) throw InputError("--vup", vec_text(g.vup) + " is not a direction");
    if (g.normal.normalized().cross(g.vup.normalized()).norm() < 1e-6)
      throw InputError("--vup", vec_text(g.vup) + " is parallel to the normal " + vec_text(g.normal) + ": accepted any other direction");
  }
}

ProjectionFrame resolve(const CArmGeometry& g) {
  validate(g);
  ProjectionFrame f;
  // the source direction n (isocentre -> source) and the image's up direction
  Vec3 n, up;
  if (g.use_normal) {
    n = g.normal.normalized();
    up = g.vup;
  } else {
    // zero pose AP: source at +y, up +z; cranial tilts the detector (-n) towards +z, then LAO
    // turns it about the long axis towards +x
    const Mat3 r = (Eigen::AngleAxisd(rad(g.lao_deg), Vec3::UnitZ()) * Eigen::AngleAxisd(-rad(g.cranial_deg), Vec3::UnitX()))
                       .toRotationMatrix();
    n = r * Vec3(0.0, 1.0, 0.0);
    up = r * Vec3(0.0, 0.0, 1.0);
  }
  // clinical u = n x up (seen from the detector), plastimatch's u = up x n; v = down the image
  Vec3 u = (g.axes == DetectorAxes::kClinical ? n.cross(up) : up.cross(n)).normalized();
  Vec3 v = g.axes == DetectorAxes::kClinical ? n.cross(u) : u.cross(n);
  // in-plane rotation: the displayed content turns counter-clockwise by rotation_deg
  if (g.rotation_deg != 0.0) {
    const double c = std::cos(rad(g.rotation_deg)), s = std::sin(rad(g.rotation_deg));
    const Vec3 u2 = c * u + s * v, v2 = -s * u + c * v;
    u = u2;
    v = v2;
  }
  f.normal = n;
  f.u_axis = u;
  f.v_axis = v;
  f.p_isocentre_mm = g.isocentre_mm - g.table_mm;
  f.p_source_mm = f.p_isocentre_mm + g.sad_mm * n;
  f.p_detector_centre_mm = f.p_source_mm - g.sid_mm * n;
  f.width = g.detector_px[0];
  f.height = g.detector_px[1];
  f.du_mm = g.detector_mm[0] / g.zoom / f.width;
  f.dv_mm = g.detector_mm[1] / g.zoom / f.height;
  f.sid_mm = g.sid_mm;
  f.sad_mm = g.sad_mm;
  f.collimation_px = g.collimation_px == std::array<int, 4>{{0, 0, 0, 0}} ? std::array<int, 4>{{0, 0, f.width, f.height}}
                                                                          : g.collimation_px;
  return f;
}

DetectorPoint project_point(const ProjectionFrame& f, const Vec3& p_lps_mm) {
  const Vec3 d = p_lps_mm - f.p_source_mm;
  DetectorPoint out;
  out.depth_mm = -d.dot(f.normal);
  if (!(out.depth_mm > 0.0)) {
    out.u_px = out.v_px = std::numeric_limits<double>::quiet_NaN();
    return out;
  }
  const double m = f.sid_mm / out.depth_mm;  // magnification onto the detector plane
  out.u_px = d.dot(f.u_axis) * m / f.du_mm + 0.5 * (f.width - 1);
  out.v_px = d.dot(f.v_axis) * m / f.dv_mm + 0.5 * (f.height - 1);
  return out;
}

DetectorPoint project_point(const CArmGeometry& g, const Vec3& p_lps_mm) { return project_point(resolve(g), p_lps_mm); }

PixelRay pixel_ray(const ProjectionFrame& f, double u, double v) {
  PixelRay r;
  r.origin = f.p_source_mm;
  r.p_pixel_mm = f.p_detector_centre_mm + (u - 0.5 * (f.width - 1)) * f.du_mm * f.u_axis +
                 (v - 0.5 * (f.height - 1)) * f.dv_mm * f.v_axis;
  r.direction = (r.p_pixel_mm - r.origin).normalized();
  return r;
}

PixelRay pixel_ray(const CArmGeometry& g, double u, double v) { return pixel_ray(resolve(g), u, v); }

Vec3 volume_centre_mm(const ImageGeometry& image) {
  const Vec3 mid(0.5 * (image.size[0] - 1), 0.5 * (image.size[1] - 1), 0.5 * (image.size[2] - 1));
  return image.index_to_physical(mid);
}

double parse_zoom(const std::string& text, double detector_width_mm) {
  const std::string accepted = "accepted a magnification >= 1 (\"1.5\") or a field size preset \"48cm\", \"42cm\", \"32cm\", "
                               "\"22cm\", \"16cm\" (any NNcm up to the detector's width)";
  std::string t = text;
  const bool cm = t.size() > 2 && t.compare(t.size() - 2, 2, "cm") == 0;
  if (cm) t.resize(t.size() - 2);
  char* end = nullptr;
  const double x = std::strtod(t.c_str(), &end);
  if (t.empty() || end != t.c_str() + t.size() || !std::isfinite(x) || x <= 0.0)
    throw InputError("--zoom", "\"" + text + "\" is not a zoom: " + accepted);
  const double zoom = cm ? detector_width_mm / (10.0 * x) : x;
  if (zoom < 1.0 - 1e-12 || zoom > 100.0)
    throw InputError("--zoom", "\"" + text + "\" gives a magnification of " + format_number(zoom) + " on a " +
                                   format_number(detector_width_mm) + " mm detector: " + accepted);
  return std::max(1.0, zoom);
}

}  // namespace vasculab
