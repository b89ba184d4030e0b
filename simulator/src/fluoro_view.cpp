// A session's fluoroscopy: cached background and lumen images per pose, contrast, instruments,
// detector (fluoro_view.h).
#include "vasculab/simulator/fluoro_view.h"

#include <algorithm>
#include <cmath>

#include "vasculab/common/error.h"

namespace vasculab {

using Eigen::Vector3d;

InstrumentXray instrument_xray_of(const InstrumentSpec& spec) {
  InstrumentXray x;
  const InstrumentSection& tip = spec.sections.front();
  x.outer_radius_mm = 0.5 * tip.outer_diameter_mm;
  x.inner_radius_mm = 0.5 * tip.inner_diameter_mm;
  // estimates in excess of blood at ~50 keV (FLUORO.md "Sessions"): a guidewire's nitinol or
  // steel core ~1.5/mm, a catheter's barium- or bismuth-filled polymer wall ~0.08/mm, platinum-
  // iridium marker bands ~10/mm (dense enough to be black)
  const bool wire = spec.kind == InstrumentKind::kGuidewire;
  x.mu_per_mm = wire ? 1.5 : (tip.radio_opaque ? 0.12 : 0.08);
  for (const MarkerBand& b : spec.marker_bands) {
    InstrumentBand band;
    band.from_tip_start_mm = b.from_tip_mm;
    band.from_tip_end_mm = b.from_tip_mm + b.length_mm;
    band.mu_per_mm = 10.0;
    x.bands.push_back(band);
  }
  std::sort(x.bands.begin(), x.bands.end(), [](const InstrumentBand& a, const InstrumentBand& b) { return a.from_tip_start_mm < b.from_tip_start_mm; });
  validate_instrument_xray(x);
  return x;
}

PinholeCamera pinhole_of(const ProjectionFrame& f) {
  // the central ray runs from the source along a = -normal; a point's depth is w = a.(x - S), and
  // its pixel u = (SID / du) (x - S).u_axis / w + (W - 1) / 2 (the detector centre lies on the
  // central ray), likewise v: rows of P over homogeneous x
  const Vector3d a = -f.normal;
  const Vector3d ru = (f.sid_mm / f.du_mm) * f.u_axis + 0.5 * (f.width - 1) * a;
  const Vector3d rv = (f.sid_mm / f.dv_mm) * f.v_axis + 0.5 * (f.height - 1) * a;
  Eigen::Matrix<double, 3, 4> P;
  P.block<1, 3>(0, 0) = ru.transpose();
  P.block<1, 3>(1, 0) = rv.transpose();
  P.block<1, 3>(2, 0) = a.transpose();
  P(0, 3) = -ru.dot(f.p_source_mm);
  P(1, 3) = -rv.dot(f.p_source_mm);
  P(2, 3) = -a.dot(f.p_source_mm);
  return make_pinhole_camera(P, f.width, f.height);
}

namespace {

CArmGeometry with_detector(CArmGeometry g, const DetectorOptions& d) {
  g.detector_px = {d.width, d.height};
  return g;
}

}  // namespace

FluoroView::FluoroView(const AnyImage& ct, const Centreline& centreline, const FluoroViewOptions& options)
    : o_(options),
      renderer_(make_attenuation_volume(ct, options.hu_mode), DrrOptions{DrrAlgorithm::kExact, options.drr_threads}),
      contrast_(make_contrast_model(centreline, options.contrast)),
      contrast_state_(make_contrast_state(contrast_)),
      detector_(make_detector(options.detector)),
      frame_(make_detector_frame(detector_)) {
  o_.carm = with_detector(o_.carm, o_.detector);
  validate(o_.carm);
  segment_images_.assign(contrast_.segments.size(), std::vector<float>(detector_.pixels, 0.0f));
  segment_c_.assign(contrast_.segments.size(), 0.0);
  weighted_.resize(contrast_.segments.size());
  instruments_.assign(detector_.pixels, 0.0f);
}

void FluoroView::step_contrast(bool injecting, const Vector3d& tip_mm, double rate_ml_per_s, double volume_ml, double dt_s) {
  ContrastInputs in;
  in.injecting = injecting;
  in.tip_mm = tip_mm;
  // without an injection the rate and volume are unused; they are kept valid (> 0) all the same
  in.rate_ml_per_s = injecting ? rate_ml_per_s : 1.0;
  in.volume_ml = injecting ? volume_ml : 1.0;
  vasculab::step_contrast(contrast_, in, contrast_state_, dt_s);
}

void FluoroView::pose(double lao_deg, double cranial_deg) {
  if (have_pose_ && lao_deg == lao_ && cranial_deg == cranial_) return;
  have_pose_ = true;
  lao_ = lao_deg;
  cranial_ = cranial_deg;
  pose_ = o_.carm;
  pose_.lao_deg = lao_deg;
  pose_.cranial_deg = cranial_deg;
  const DrrImage& bg = renderer_.render(pose_);
  camera_ = pinhole_of(renderer_.frame());
  // the display window over the body's line integrals in this pose: from their 1st to 99.5th
  // percentile (contrast and instruments, denser, go darker still and clip to black)
  std::vector<float> exposed;
  exposed.reserve(bg.line_integral.size());
  for (float v : bg.line_integral)
    if (std::isfinite(v)) exposed.push_back(v);
  if (!exposed.empty()) {
    auto pct = [&](double q) {
      const size_t i = std::min(exposed.size() - 1, static_cast<size_t>(q * static_cast<double>(exposed.size())));
      std::nth_element(exposed.begin(), exposed.begin() + static_cast<std::ptrdiff_t>(i), exposed.end());
      return static_cast<double>(exposed[i]);
    };
    const double lo = pct(0.01), hi = pct(0.995);
    window_ = std::max(0.5, 1.15 * (hi - lo));
    level_ = 0.5 * (hi + lo) + 0.1 * window_;
  }
  // each contrast segment's lumen as a solid tube of its radius: the path length (mm) of every ray
  // through it, weighted later by its concentration
  for (size_t k = 0; k < contrast_.segments.size(); ++k) {
    const ContrastSegment& seg = contrast_.segments[k];
    std::vector<float>& img = segment_images_[k];
    std::fill(img.begin(), img.end(), 0.0f);
    if (seg.points_mm.size() < 2) continue;
    double r = 0.0;
    for (double x : seg.radii_mm) r += x;
    InstrumentXray tube;
    tube.outer_radius_mm = r / static_cast<double>(seg.radii_mm.size());
    tube.mu_per_mm = 1.0;
    // accumulate_instrument takes nodes proximal to distal; the direction does not matter here
    accumulate_instrument(tube, seg.points_mm.data(), seg.points_mm.size(), camera_, img.data());
  }
}

const std::vector<uint8_t>& FluoroView::render(double lao_deg, double cranial_deg, const std::vector<std::vector<Vector3d>>& instruments,
                                               const std::vector<InstrumentXray>& looks, uint64_t frame_index) {
  pose(lao_deg, cranial_deg);
  std::fill(instruments_.begin(), instruments_.end(), 0.0f);
  for (size_t r = 0; r < instruments.size() && r < looks.size(); ++r)
    if (instruments[r].size() >= 2) accumulate_instrument(looks[r], instruments[r].data(), instruments[r].size(), camera_, instruments_.data());
  segment_concentrations(contrast_, contrast_state_, segment_c_.data());
  const double mu = contrast_mu_per_mm(o_.agent);
  for (size_t k = 0; k < weighted_.size(); ++k) weighted_[k] = WeightedImage{segment_images_[k].data(), static_cast<float>(segment_c_[k] * mu)};
  FrameInputs in;
  const DrrImage& bg = renderer_.render(pose_);  // cached: the pose is unchanged since pose()
  in.background = bg.line_integral.data();
  in.extra = weighted_.data();
  in.extra_count = weighted_.size();
  in.instruments = instruments_.data();
  in.photons_per_pixel = o_.photons_per_pixel;
  in.window = window_;
  in.level = level_;
  compose_frame(detector_, in, frame_index, frame_);
  return frame_.display;
}

}  // namespace vasculab
