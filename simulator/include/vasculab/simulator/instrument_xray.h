#pragma once
// Analytic line integrals of instruments (issue 10, pure geometry): the chord of a ray through a
// cylinder piece cut by two planes, a hollow tube's wall as the outer chord less the inner, and
// the accumulation of a polyline instrument (catheter or guidewire, with denser marker bands and
// tip) into an image, each segment touching only the pixels its projected bounding box covers.
// Consecutive segments are cut by the planes bisecting their joints (mitred), so a bent tube is
// counted once everywhere. Positions LPS mm, attenuation 1/mm in excess of the blood an instrument
// displaces; a line integral is dimensionless. Images are float, row-major, W x H: pixel (x, y)
// at index y * W + x, pixel centres at integer (u, v) = (x, y). Nothing here allocates.
#include <Eigen/Dense>
#include <cstddef>
#include <vector>

#include "vasculab/modeller/image.h"

namespace vasculab {

/// Length (mm) of the ray o + t d, t >= 0 (|d| = 1), inside the solid cylinder of radius
/// radius_mm around the axis through a and b, cut by the plane through a with normal n_a and the
/// plane through b with normal n_b (both pointing from a towards b: the kept region is
/// (p - a).n_a >= 0 and (p - b).n_b <= 0). Flat caps: n_a = n_b = (b - a) / |b - a|.
double cylinder_chord_mm(const Vec3& o, const Vec3& d, const Vec3& a, const Vec3& b, double radius_mm, const Vec3& n_a,
                         const Vec3& n_b);

/// The same with flat caps.
double cylinder_chord_mm(const Vec3& o, const Vec3& d, const Vec3& a, const Vec3& b, double radius_mm);

/// Length (mm) of the ray in the wall of a flat-capped hollow tube from a to b: the chord of the
/// outer cylinder less that of the inner (inner_radius_mm 0: a solid rod).
double tube_wall_chord_mm(const Vec3& o, const Vec3& d, const Vec3& a, const Vec3& b, double outer_radius_mm,
                          double inner_radius_mm);

/// A stretch of an instrument with other material: a platinum marker band, a radiopaque tip coil.
struct InstrumentBand {
  double from_tip_start_mm = 0.0;   ///< arc length back from the distal tip where it starts (>= 0)
  double from_tip_end_mm = 0.0;     ///< and ends (> start)
  double mu_per_mm = 0.0;           ///< its material's attenuation, 1/mm
  bool solid = false;               ///< fills the whole cross-section (a closed tip), not only the wall
};

/// How an instrument looks to X-rays. Radii in mm, attenuation 1/mm.
struct InstrumentXray {
  double outer_radius_mm = 0.5;
  double inner_radius_mm = 0.0;     ///< 0: a solid wire; < outer: a catheter's lumen
  double mu_per_mm = 0.05;          ///< wall material, in excess of blood
  std::vector<InstrumentBand> bands;  ///< sorted by start, not overlapping
};

/// Throws InputError("instrument") naming the field for radii not 0 <= inner < outer (finite),
/// a negative or non-finite attenuation, or bands unsorted, overlapping or empty.
void validate_instrument_xray(const InstrumentXray& xray);

/// A pinhole projection: pixel (u, v) of a point x is (p0 / p2, p1 / p2), p = P [x; 1], in front of
/// the camera when p2 > 0. Built by make_pinhole_camera, which keeps M^-1 (P = [M | p4]) and the
/// centre C = -M^-1 p4 (the X-ray source): the ray of pixel (u, v) leaves C along M^-1 [u; v; 1].
struct PinholeCamera {
  Eigen::Matrix<double, 3, 4> P = Eigen::Matrix<double, 3, 4>::Zero();
  int width = 0, height = 0;
  Eigen::Matrix3d M_inv = Eigen::Matrix3d::Identity();
  Vec3 centre_mm = Vec3::Zero();
};

/// Throws InputError("camera") for a size outside 1..16384 or a singular or non-finite M.
PinholeCamera make_pinhole_camera(const Eigen::Matrix<double, 3, 4>& P, int width, int height);

/// The unit direction of pixel (u, v)'s ray from camera.centre_mm.
Vec3 pixel_ray(const PinholeCamera& camera, double u, double v);

/// Adds scale times the line integral of the instrument (nodes_mm[0 .. n-1] proximal to distal
/// tip, LPS mm) along each pixel's ray into `image` (width * height values). Each segment visits
/// only the pixels of the bounding box of its projected, radius-grown 3-D box. No allocation.
void accumulate_instrument(const InstrumentXray& xray, const Vec3* nodes_mm, size_t n, const PinholeCamera& camera,
                           float* image, float scale = 1.0f);

/// Adds the line integral along each of `rays` rays (origins_mm[k], unit directions[k], t >= 0)
/// into out[k], testing every segment against every ray: for any ray geometry, and the reference
/// of accumulate_instrument. No allocation.
void accumulate_instrument_rays(const InstrumentXray& xray, const Vec3* nodes_mm, size_t n, const Vec3* origins_mm,
                                const Vec3* directions, size_t rays, float* out);

}  // namespace vasculab
