#pragma once
// The session's window (issue 11, `vasculab run` without --headless): the live fluoroscopy of a
// running session (the last frame held while the pedal is up), with the session's time, the
// fluoroscopy state and the goals in its title. Closing it (or Escape) ends the session. GLFW and
// OpenGL stay inside session_window.cpp; construct and use it on the main thread.
#include <memory>
#include <string>

#include "vasculab/scenarios/session.h"
#include "vasculab/scenarios/session_fluoro.h"

namespace vasculab {

class SessionWindow final : public SessionObserver {
 public:
  /// Opens a window of `pixels` x `pixels` showing `fluoro`'s frames. RuntimeError when there is
  /// no X display (naming --headless) or no OpenGL.
  SessionWindow(const SessionFluoro& fluoro, const std::string& title, int pixels);
  ~SessionWindow() override;
  /// Redraws at most every 16 ms of the session's time, when a new frame was rendered; polls the
  /// window's events.
  void on_step(const SessionModel& model, const SessionControls& controls, const SessionState& state) override;
  bool wants_stop() const override { return closed_; }
  int64_t frames_shown() const { return shown_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  const SessionFluoro& fluoro_;
  std::string title_;
  bool closed_ = false;
  double last_draw_s_ = -1.0;
  int64_t last_rendered_ = -1, shown_ = 0;
};

}  // namespace vasculab
