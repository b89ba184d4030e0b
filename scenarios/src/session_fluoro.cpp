// A session's fluoroscopy frames (session_fluoro.h).
#include "vasculab/scenarios/session_fluoro.h"

#include <cstdio>

#include "vasculab/modeller/png_io.h"

namespace vasculab {

SessionFluoro::SessionFluoro(const SessionModel& m, const AnyImage& ct, const SessionFluoroOptions& options) : o_(options) {
  // blood enters where o_.view.contrast.root_mm says, else at the centreline's widest end (the
  // phantoms' aortic inlet)
  view_ = std::make_unique<FluoroView>(ct, session_centreline(m), o_.view);
  for (const InstrumentSpec& s : m.specs) looks_.push_back(instrument_xray_of(s));
  paths_.resize(m.specs.size());
  // contrast leaves from the first instrument with a lumen (a catheter), else the first one
  catheter_rod_ = 0;
  for (size_t r = 0; r < m.specs.size(); ++r)
    if (m.specs[r].sections.front().inner_diameter_mm > 0.0) {
      catheter_rod_ = static_cast<int>(r);
      break;
    }
  if (!o_.frames_dir.empty()) std::filesystem::create_directories(o_.frames_dir);
}

void SessionFluoro::on_step(const SessionModel& m, const SessionControls& c, const SessionState& s) {
  const double dt = m.instruments.solver.dt_s;
  if (c.actions.inject_ml > 0.0) bolus_ml_ = c.actions.inject_ml;
  const bool injecting = s.inject_left_ml > 0.0 || c.actions.inject_ml > 0.0;
  view_->step_contrast(injecting, s.sim.rods[static_cast<size_t>(catheter_rod_)].tip_mm, std::max(s.inject_rate_ml_per_s, 0.1),
                       std::max(bolus_ml_, 0.1), dt);
  if (!s.pulse_this_step) return;
  if (o_.fps > 0.0 && s.time_s - last_written_s_ < 1.0 / o_.fps - 1e-9) return;
  for (size_t r = 0; r < paths_.size(); ++r) {
    paths_[r] = rod_positions(s.sim, static_cast<int>(r));
    std::reverse(paths_[r].begin(), paths_[r].end());  // sheath to tip
  }
  const std::vector<uint8_t>& img = view_->render(s.carm_lao_deg, s.carm_cranial_deg, paths_, looks_, static_cast<uint64_t>(s.metrics.fluoro_frames));
  ++rendered_;
  last_ = img;
  const double in_vessels = contrast_in_branches_ml(view_->contrast_model(), view_->contrast_state());
  if (in_vessels > peak_ml_ || peak_.empty()) {
    peak_ml_ = in_vessels;
    peak_ = img;
  }
  last_written_s_ = s.time_s;
  if (o_.frames_dir.empty()) return;
  char name[64];
  std::snprintf(name, sizeof name, "frame_%05lld.png", static_cast<long long>(written_));
  write_png_gray8(img, view_->width(), view_->height(), o_.frames_dir / name);
  ++written_;
}

}  // namespace vasculab
