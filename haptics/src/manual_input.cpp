// Keys and sticks to insertion and roll (manual_input.h).
#include "vasculab/haptics/manual_input.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"

namespace vasculab {

void check_manual_mapping(const ManualMapping& m, const char* who) {
  const std::string w = who;
  auto positive = [&](double v, const char* field) {
    if (!(std::isfinite(v) && v > 0.0))
      throw InputError(w + "." + field, "is " + format_number(v) + "; accepted: a finite number > 0");
  };
  if (m.channels < 1 || m.channels > kMaxDeviceChannels)
    throw InputError(w + ".channels", "is " + std::to_string(m.channels) + "; accepted: 1 to " + std::to_string(kMaxDeviceChannels));
  positive(m.insert_mm_per_s, "insert_mm_per_s");
  positive(m.roll_rad_per_s, "roll_rad_per_s");
  positive(m.inject_ml_per_s, "inject_ml_per_s");
  positive(m.max_depth_mm, "max_depth_mm");
  if (!(std::isfinite(m.fast_factor) && m.fast_factor >= 1.0))
    throw InputError(w + ".fast_factor", "is " + format_number(m.fast_factor) + "; accepted: a finite number >= 1");
  if (!(m.deadzone >= 0.0 && m.deadzone <= 0.9))
    throw InputError(w + ".deadzone", "is " + format_number(m.deadzone) + "; accepted: 0 to 0.9");
  if (m.stale_us <= 0) throw InputError(w + ".stale_us", "is " + std::to_string(m.stale_us) + "; accepted: > 0");
  if (m.max_step_us <= 0) throw InputError(w + ".max_step_us", "is " + std::to_string(m.max_step_us) + "; accepted: > 0");
}

ManualControls keyboard_controls(const KeyboardKeys& k, int current_channel, const ManualMapping& m) {
  ManualControls c;
  const double speed = k.shift ? m.fast_factor : 1.0;
  c.insert = speed * ((k.up ? 1.0 : 0.0) - (k.down ? 1.0 : 0.0));
  c.roll = speed * ((k.right ? 1.0 : 0.0) - (k.left ? 1.0 : 0.0));
  c.inject = k.i ? 1.0 : 0.0;
  c.active_channel = std::clamp(current_channel, 0, m.channels - 1);
  for (int d = 0; d < 3; ++d)
    if (k.digit[static_cast<size_t>(d)] && d < m.channels) c.active_channel = d;
  c.buttons = (k.space ? 1u : 0u) | (k.enter ? 2u : 0u);
  c.pedals = (k.f ? 1u : 0u) | (k.c ? 2u : 0u);
  return c;
}

double apply_deadzone(double a, double deadzone) {
  if (!std::isfinite(a)) return 0.0;
  const double mag = std::abs(a);
  if (mag <= deadzone) return 0.0;
  return std::copysign(std::min(1.0, (mag - deadzone) / (1.0 - deadzone)), a);
}

ManualControls gamepad_controls(const GamepadSnapshot& pad, const GamepadSnapshot& previous, int current_channel,
                                const ManualMapping& m) {
  enum { kA = 0, kB = 1, kX = 2, kY = 3, kLB = 4, kRB = 5 };
  ManualControls c;
  c.insert = -apply_deadzone(pad.axes[1], m.deadzone);  // stick up is -1
  c.roll = apply_deadzone(pad.axes[2], m.deadzone);
  // a trigger rests at -1: its pull 0..1
  c.inject = std::max(0.0, apply_deadzone(0.5 * (static_cast<double>(pad.axes[5]) + 1.0), m.deadzone));
  int ch = std::clamp(current_channel, 0, m.channels - 1);
  if (pad.buttons[kRB] && !previous.buttons[kRB]) ch = (ch + 1) % m.channels;
  if (pad.buttons[kLB] && !previous.buttons[kLB]) ch = (ch + m.channels - 1) % m.channels;
  c.active_channel = ch;
  c.buttons = (pad.buttons[kA] ? 1u : 0u) | (pad.buttons[kB] ? 2u : 0u);
  c.pedals = (pad.buttons[kX] ? 1u : 0u) | (pad.buttons[kY] ? 2u : 0u);
  return c;
}

void advance_manual(const ManualMapping& m, const ManualControls& c, int64_t now_us, ManualState& s, DeviceReading& out) {
  const int64_t step_us = s.last_us < 0 ? 0 : std::clamp<int64_t>(now_us - s.last_us, 0, m.max_step_us);
  s.last_us = now_us;
  const bool fresh = c.sampled_us >= 0 && c.connected && now_us - c.sampled_us <= m.stale_us;
  const double dt_s = 1e-6 * static_cast<double>(step_us);
  if (fresh) {
    const size_t ch = static_cast<size_t>(std::clamp(c.active_channel, 0, m.channels - 1));
    const double insert = std::isfinite(c.insert) ? c.insert : 0.0;
    const double roll = std::isfinite(c.roll) ? c.roll : 0.0;
    const double inject = std::isfinite(c.inject) ? std::clamp(c.inject, 0.0, 1.0) : 0.0;
    s.depth_mm[ch] = std::clamp(s.depth_mm[ch] + insert * m.insert_mm_per_s * dt_s, 0.0, m.max_depth_mm);
    s.roll_rad[ch] += roll * m.roll_rad_per_s * dt_s;
    s.syringe_ml += inject * m.inject_ml_per_s * dt_s;
  }
  out = DeviceReading{};
  out.time_us = now_us;
  out.sequence = ++s.sequence;
  for (int ch = 0; ch < m.channels; ++ch) {
    const size_t i = static_cast<size_t>(ch);
    out.channel[i].present = true;
    out.channel[i].depth_mm = s.depth_mm[i];
    out.channel[i].roll_rad = s.roll_rad[i];
  }
  out.buttons = fresh ? c.buttons : 0u;
  out.pedals = fresh ? c.pedals : 0u;
  out.syringe_ml = s.syringe_ml;
  out.deadman = fresh;
  out.homed = true;
}

}  // namespace vasculab
