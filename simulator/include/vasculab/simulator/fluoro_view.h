#pragma once
// A session's fluoroscopy (issue 10, put together): the background DRR of the patient's CT cached
// per C-arm pose, one lumen path-length image per contrast segment (also per pose), contrast
// transported along the centreline as it is injected, the instruments' analytic line integrals
// every frame, and the detector chain to an 8-bit display image. See simulator/FLUORO.md
// "Sessions". Units: mm, s, ml; images width x height, row 0 first.
#include <Eigen/Dense>

#include <cstdint>
#include <string>
#include <vector>

#include "vasculab/modeller/image.h"
#include "vasculab/modeller/mesh.h"
#include "vasculab/simulator/carm.h"
#include "vasculab/simulator/contrast.h"
#include "vasculab/simulator/detector.h"
#include "vasculab/simulator/drr.h"
#include "vasculab/simulator/instrument.h"
#include "vasculab/simulator/instrument_xray.h"

namespace vasculab {

struct FluoroViewOptions {
  CArmGeometry carm;                  ///< the base pose (SID, SAD, detector); angles set per frame
  DetectorOptions detector;           ///< its width and height override carm.detector_px
  ContrastOptions contrast;
  ContrastAgent agent;
  HuMode hu_mode = HuMode::kPhysical;
  double photons_per_pixel = 20000.0; ///< dose level per frame, quanta
  int drr_threads = 2;
};

/// How an instrument of the catalogue looks on X-ray: its distal section's radii, a wire's metal
/// core or a catheter's radio-opaque polymer, marker bands of platinum-iridium (estimates, in
/// FLUORO.md "Sessions").
InstrumentXray instrument_xray_of(const InstrumentSpec& spec);

/// The pinhole camera of a resolved C-arm frame: the same pixels as its DRR (pixel centres at
/// integer u, v).
PinholeCamera pinhole_of(const ProjectionFrame& frame);

/// Caches per pose and renders frames. Not thread-safe; one per session.
class FluoroView {
 public:
  /// `ct` (HU) gives the background, `centreline` (LPS, radii) the lumen the contrast fills.
  /// Throws InputError for bad options or an empty CT.
  FluoroView(const AnyImage& ct, const Centreline& centreline, const FluoroViewOptions& options);

  /// Advances the contrast by dt_s: `injecting` with the catheter tip at tip_mm at rate ml/s
  /// (volume: the bolus's). No allocation.
  void step_contrast(bool injecting, const Eigen::Vector3d& tip_mm, double rate_ml_per_s, double volume_ml, double dt_s);

  /// One displayed frame at pose (lao, cranial): the background and segment images re-rendered
  /// when the pose changed; the instruments (each a polyline from the sheath to the tip, LPS mm)
  /// drawn; detected with noise from (seed, frame_index). Returns the 8-bit image (width x height).
  const std::vector<uint8_t>& render(double lao_deg, double cranial_deg, const std::vector<std::vector<Eigen::Vector3d>>& instruments,
                                     const std::vector<InstrumentXray>& looks, uint64_t frame_index);

  /// The last frame's buffers: its line integrals, counts, log image (`measured`, what DSA and
  /// roadmaps work on) and display.
  const DetectorFrame& detector_frame() const { return frame_; }
  /// The display window over the log image in the current pose (width, centre).
  double window() const { return window_; }
  double level() const { return level_; }
  int width() const { return detector_.options.width; }
  int height() const { return detector_.options.height; }
  const ContrastModel& contrast_model() const { return contrast_; }
  const ContrastState& contrast_state() const { return contrast_state_; }
  const ProjectionFrame& frame() const { return renderer_.frame(); }
  /// Times the background was re-cast (pose changes).
  long background_renders() const { return renderer_.renders(); }

 private:
  void pose(double lao_deg, double cranial_deg);
  FluoroViewOptions o_;
  DrrRenderer renderer_;
  ContrastModel contrast_;
  ContrastState contrast_state_;
  Detector detector_;
  DetectorFrame frame_;
  PinholeCamera camera_;
  bool have_pose_ = false;
  double lao_ = 0.0, cranial_ = 0.0;
  CArmGeometry pose_;
  double window_ = 4.0, level_ = 3.0;  ///< display window over the log image, per pose
  std::vector<std::vector<float>> segment_images_;  ///< per contrast segment: lumen path length, mm
  std::vector<double> segment_c_;
  std::vector<WeightedImage> weighted_;
  std::vector<float> instruments_;
};

}  // namespace vasculab
