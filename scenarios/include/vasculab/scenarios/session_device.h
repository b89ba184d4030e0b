#pragma once
// A session driven by a device (issue 11 `vasculab run --device SPEC`): the device's channels
// move the instruments (channel c drives instrument c: the channel's depth and roll relative to
// where it was when the session started, added to the instrument's initial depth and roll), its
// pedal 0 is the fluoroscopy pedal, a rising syringe reading injects contrast, button 1 selects
// the next instrument; the instruments' proximal forces and torques go back to the device through
// the haptic loop (its own 1 kHz thread and the safety chain, haptics/SAFETY.md). The session
// steps in real time on the calling thread, which also pumps the device (keyboard, gamepad).
#include <string>

#include "vasculab/haptics/device.h"
#include "vasculab/scenarios/session.h"

namespace vasculab {

struct DeviceSessionOptions {
  double duration_s = 0.0;     ///< wall/simulated seconds at most (0: the task's time limit)
  bool stop_when_done = true;  ///< end one second after every goal is met
  double inject_ml_per_s = 3.0;  ///< the rate a syringe's rise is delivered at
};

struct DeviceSessionResult {
  std::string stopped_because;    ///< "duration", "time limit", "goals reached", "device lost"
  double wall_s = 0.0;
  int64_t late_steps = 0;         ///< steps that began more than 1 ms after their time
  double max_force_N = 0.0;       ///< largest force the loop sent
  int64_t device_fault_ticks = 0;
  bool realtime = false;          ///< the haptic loop got SCHED_FIFO
  std::string realtime_note;
};

/// Runs the session from `state` (start_session's) with `device` (opened, not yet connected) until
/// the duration, the time limit or (with stop_when_done) a second after the last goal. Connects,
/// homes and, once Ready, enables the device; closes it at the end (zero force). RuntimeError when
/// the device cannot be connected.
DeviceSessionResult run_device_session(const SessionModel& model, HapticDevice& device, const DeviceSessionOptions& options,
                                       SessionState& state, SessionObserver* observer);

}  // namespace vasculab
