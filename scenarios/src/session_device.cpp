// A session driven by a device, in real time, with force feedback through the haptic loop
// (session_device.h).
#include "vasculab/scenarios/session_device.h"

#include <chrono>
#include <cmath>
#include <limits>

#include "vasculab/common/error.h"
#include "vasculab/haptics/loop.h"
#include "vasculab/haptics/runner.h"

namespace vasculab {

DeviceSessionResult run_device_session(const SessionModel& m, HapticDevice& device, const DeviceSessionOptions& o, SessionState& s,
                                       SessionObserver* observer) {
  DeviceSessionResult res;
  if (!device.connect()) throw RuntimeError("run: the device '" + device.capabilities().name + "' could not be connected");
  device.home();
  HapticRunner runner(device, SafetyLimits{});
  SteadyClock clock;
  HapticLoop loop(clock, runner, LoopOptions{});
  loop.start();
  const size_t rods = s.sim.rods.size();
  const int channels = std::min<int>(device.capabilities().channels, static_cast<int>(std::min<size_t>(rods, kMaxChannels)));
  SessionControls c;
  c.motion.assign(rods, ScriptMotion{});
  c.device_depth_mm.assign(rods, std::numeric_limits<double>::quiet_NaN());
  c.device_roll_rad.assign(rods, std::numeric_limits<double>::quiet_NaN());
  DeviceReading r{}, start{};
  bool have_start = false;
  uint32_t last_pedals = 0, last_buttons = 0;
  double last_syringe = 0.0;
  const double dt = m.instruments.solver.dt_s;
  const double limit_s = o.duration_s > 0.0 ? o.duration_s : m.scenario.task.time_limit_s;
  double done_at = -1.0;
  const int64_t t0 = clock.now_us();
  for (;;) {
    const int64_t due = t0 + static_cast<int64_t>(std::llround(static_cast<double>(s.steps) * dt * 1e6));
    clock.sleep_until_us(due);
    const int64_t now = clock.now_us();
    if (now - due > 1000) ++res.late_steps;
    device.pump(now);
    c.actions = ScriptActions{};
    if (runner.latest_reading(r) && r.homed) {
      if (!have_start) {
        start = r;
        have_start = true;
        last_pedals = r.pedals;
        last_buttons = r.buttons;
        last_syringe = r.syringe_ml;
      }
      for (int ch = 0; ch < channels; ++ch) {
        const size_t i = static_cast<size_t>(ch);
        if (!r.channel[i].present || !start.channel[i].present) continue;
        c.device_depth_mm[i] = m.initial_depth_mm[i] + (r.channel[i].depth_mm - start.channel[i].depth_mm);
        c.device_roll_rad[i] = r.channel[i].roll_rad - start.channel[i].roll_rad;
      }
      // pedal 0: fluoroscopy while pressed; button 1: the next instrument; a rising syringe: contrast
      if ((r.pedals & 1u) != (last_pedals & 1u)) c.actions.fluoro = (r.pedals & 1u) ? 1 : 0;
      if ((r.buttons & 2u) && !(last_buttons & 2u)) c.actions.select = static_cast<int>((static_cast<size_t>(s.active_rod) + 1) % rods);
      if (r.syringe_ml > last_syringe + 0.05) {
        c.actions.inject_ml = r.syringe_ml - last_syringe;
        c.actions.inject_ml_per_s = o.inject_ml_per_s;
        last_syringe = r.syringe_ml;
      }
      last_pedals = r.pedals;
      last_buttons = r.buttons;
    }
    session_step(m, c, s);
    if (observer) observer->on_step(m, c, s);
    if (observer && observer->wants_stop()) {
      res.stopped_because = "window closed";
      break;
    }
    // the instruments' proximal reactions, felt at the hand (force > 0 pushes towards depth)
    LocalForceModel f;
    f.published_us = clock.now_us();
    f.channels = channels;
    for (int ch = 0; ch < channels; ++ch) {
      const size_t i = static_cast<size_t>(ch);
      f.channel[i].depth_mm = r.channel[i].depth_mm;
      f.channel[i].roll_rad = r.channel[i].roll_rad;
      f.channel[i].force_N = -s.sim.rods[i].axial_force_N;
      f.channel[i].torque_Nmm = -s.sim.rods[i].torque_Nmm;
    }
    runner.publish(f);
    if (device.state() == DeviceState::kDisconnected && have_start) {
      res.stopped_because = "device lost";
      break;
    }
    if (s.goals_done == static_cast<int>(m.goal_target.size()) && !m.goal_target.empty() && done_at < 0.0) done_at = s.time_s;
    if (o.stop_when_done && done_at >= 0.0 && s.time_s >= done_at + 1.0) {
      res.stopped_because = "goals reached";
      break;
    }
    if (s.time_s >= limit_s - 1e-9) {
      res.stopped_because = o.duration_s > 0.0 ? "duration" : "time limit";
      break;
    }
  }
  loop.stop();
  device.close();
  res.wall_s = 1e-6 * static_cast<double>(clock.now_us() - t0);
  const LoopStats ls = loop.stats();
  res.realtime = ls.realtime;
  res.realtime_note = ls.realtime_note;
  res.max_force_N = runner.stats().max_force_N;
  res.device_fault_ticks = runner.stats().device_faults;
  return res;
}

}  // namespace vasculab
