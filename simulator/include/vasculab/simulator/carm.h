#pragma once
// C-arm geometry of the simulated fluoroscope (simulator/FLUORO.md): a point source and a flat
// detector around an isocentre, all in the patient's LPS frame (mm). Two ways to pose it: the
// clinical one (LAO/RAO, cranial/caudal, table, zoom, collimation, image rotation) and
// plastimatch's (isocentre, detector normal, up vector), both resolved to one ProjectionFrame that
// the ray caster, the contrast overlay and the instrument overlay share.
#include <array>
#include <string>

#include "vasculab/modeller/image.h"

namespace vasculab {

/// How the detector's pixel axes are named. Clinical: the image as shown on the monitor, seen from
/// the detector towards the source (AP: patient left on the right, head up). Plastimatch: the
/// image as `plastimatch drr` writes it, the beam's eye view (AP: patient left on the left).
enum class DetectorAxes { kClinical, kPlastimatch };

/// Every parameter of one C-arm pose. Zero pose is AP: the source is posterior (+y) of the
/// isocentre at distance SAD, the detector anterior, the image's up towards the head (+z).
struct CArmGeometry {
  double sid_mm = 1200.0;                 ///< source to detector plane, mm (> sad_mm)
  double sad_mm = 800.0;                  ///< source to isocentre, mm (> 0)
  std::array<int, 2> detector_px{{512, 512}};       ///< pixels: width (columns u), height (rows v)
  std::array<double, 2> detector_mm{{300.0, 300.0}};  ///< detector's full active size, width x height, mm
  double lao_deg = 0.0;       ///< rotation about the patient's long axis; + LAO (detector to patient left), - RAO
  double cranial_deg = 0.0;   ///< tilt towards the head; + cranial (detector towards +z), - caudal
  double rotation_deg = 0.0;  ///< in-plane image rotation: the displayed image turns counter-clockwise by this
  Vec3 isocentre_mm{0.0, 0.0, 0.0};  ///< the patient point (LPS) at the isocentre with the table at zero
  Vec3 table_mm{0.0, 0.0, 0.0};      ///< table offset (LPS axes): the patient moves by this relative to the isocentre
  double zoom = 1.0;  ///< magnification (>= 1): the field is detector_mm / zoom, read out on the same pixels
  /// open collimator rectangle, pixel index ranges [u0, u1) x [v0, v1); {0,0,0,0}: fully open.
  std::array<int, 4> collimation_px{{0, 0, 0, 0}};
  /// plastimatch-style pose instead of lao/cranial: `normal` points from the isocentre towards the
  /// source (plastimatch's -n) and `vup` towards the detector's top row (--vup).
  bool use_normal = false;
  Vec3 normal{0.0, 1.0, 0.0};
  Vec3 vup{0.0, 0.0, 1.0};
  DetectorAxes axes = DetectorAxes::kClinical;
};

/// A pose resolved to points and axes (LPS mm). Pixel (u, v) (u the column, v the row, both from
/// 0) has its centre at p_detector_centre_mm + (u - (width-1)/2) du_mm u_axis + (v - (height-1)/2)
/// dv_mm v_axis, as plastimatch places pixel centres.
struct ProjectionFrame {
  Vec3 p_source_mm;
  Vec3 p_isocentre_mm;        ///< after the table offset
  Vec3 p_detector_centre_mm;  ///< where the central ray meets the detector
  Vec3 u_axis;                ///< unit: increasing column
  Vec3 v_axis;                ///< unit: increasing row (down the image)
  Vec3 normal;                ///< unit: from the detector towards the source
  double du_mm = 1.0, dv_mm = 1.0;  ///< pixel pitch on the detector
  int width = 0, height = 0;
  double sid_mm = 0.0, sad_mm = 0.0;
  std::array<int, 4> collimation_px{{0, 0, 0, 0}};  ///< open [u0, u1) x [v0, v1), clipped to the image
};

/// Checks `g`; throws InputError naming the CLI option ("--sid", "--lao", ...) with the value and
/// what is accepted: SID > SAD > 0, pixels 1..16384, sizes > 0, angles within +-180 (cranial +-90),
/// zoom in [1, 100], a non-empty collimation inside the image, normal and vup not parallel.
void validate(const CArmGeometry& g);

/// The frame of pose `g` (validated first, so it throws as validate does).
ProjectionFrame resolve(const CArmGeometry& g);

/// Projection of a point: detector pixel coordinates (u_px, v_px, the same continuous pixel
/// coordinates as pixel centres use) and depth_mm, the point's distance from the source along the
/// central ray (negative behind the source).
struct DetectorPoint {
  double u_px = 0.0, v_px = 0.0, depth_mm = 0.0;
};
/// Projects the LPS point `p_lps_mm` onto the detector of `frame`; for depth_mm <= 0 u and v are NaN.
DetectorPoint project_point(const ProjectionFrame& frame, const Vec3& p_lps_mm);
/// As above, resolving `g` first (a few trigonometric calls; resolve once for many points).
DetectorPoint project_point(const CArmGeometry& g, const Vec3& p_lps_mm);

/// The ray of pixel coordinates (u, v): it starts at the source (origin, LPS mm) with unit
/// direction towards the pixel centre, which is p_pixel_mm.
struct PixelRay {
  Vec3 origin;
  Vec3 direction;
  Vec3 p_pixel_mm;
};
PixelRay pixel_ray(const ProjectionFrame& frame, double u, double v);
PixelRay pixel_ray(const CArmGeometry& g, double u, double v);

/// The isocentre of the clinical default pose for `image`: the centre of its voxel box (LPS mm).
Vec3 volume_centre_mm(const ImageGeometry& image);

/// Parses "--zoom": a magnification factor ("1.5") or a field size preset in cm ("48cm", "42cm",
/// "32cm", "22cm", "16cm", or any positive "NNcm"), the square field's side, against a detector of
/// `detector_width_mm`. Throws InputError("--zoom") naming the accepted forms.
double parse_zoom(const std::string& text, double detector_width_mm);

}  // namespace vasculab
