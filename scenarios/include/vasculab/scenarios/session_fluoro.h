#pragma once
// A session's fluoroscopy frames (issue 11 `vasculab run --frames DIR [--fps N]`): a
// SessionObserver that moves the contrast with the session's injections (from the catheter's
// tip), renders a frame at each fluoroscopy pulse (at most --fps a second) from the session's
// C-arm pose and instruments, and writes it as a PNG. simulator/fluoro_view.h does the imaging.
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "vasculab/scenarios/session.h"
#include "vasculab/simulator/fluoro_view.h"

namespace vasculab {

struct SessionFluoroOptions {
  FluoroViewOptions view;
  std::filesystem::path frames_dir;  ///< where frame_NNNNN.png go (empty: none written)
  double fps = 0.0;                  ///< frames written per second at most (0: every pulse)
};

class SessionFluoro final : public SessionObserver {
 public:
  /// `ct` is the patient's CT (HU) on which the background DRR is cast; the contrast runs on the
  /// model's centreline. Creates frames_dir when given.
  SessionFluoro(const SessionModel& model, const AnyImage& ct, const SessionFluoroOptions& options);
  void on_step(const SessionModel& model, const SessionControls& controls, const SessionState& state) override;
  int64_t frames_written() const { return written_; }
  /// Frames rendered so far (whether written or not).
  int64_t frames_rendered() const { return rendered_; }
  /// The last rendered frame and the one of greatest contrast opacity (for reports); empty before any.
  const std::vector<uint8_t>& last_frame() const { return last_; }
  const std::vector<uint8_t>& peak_contrast_frame() const { return peak_; }
  int width() const { return view_->width(); }
  int height() const { return view_->height(); }
  const FluoroView& view() const { return *view_; }

 private:
  SessionFluoroOptions o_;
  std::unique_ptr<FluoroView> view_;
  std::vector<InstrumentXray> looks_;
  std::vector<std::vector<Eigen::Vector3d>> paths_;
  int catheter_rod_ = 0;
  double bolus_ml_ = 0.0;
  double last_written_s_ = -1e9;
  double peak_ml_ = 0.0;
  int64_t written_ = 0, rendered_ = 0;
  std::vector<uint8_t> last_, peak_;
};

}  // namespace vasculab
