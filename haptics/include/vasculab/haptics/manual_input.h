#pragma once
// Input-only devices driven by a person at a keyboard or a gamepad (issue 9, `keyboard` and
// `gamepad`): what the keys and sticks mean, and how held controls become insertion depths and
// rolls. Pure functions and plain structs; the GLFW side that samples the keys lives in
// glfw_devices.cpp and feeds these. Units: mm, rad, s, µs, ml.
//
// Keyboard (the device's own small window must have the focus):
//   Up / Down (or W / S)      advance / retract the active instrument
//   Left / Right (or A / D)   roll it anticlockwise / clockwise (negative / positive roll)
//   Shift                     fast: fast_factor times the speeds
//   1, 2, 3                   make channel 1, 2 or 3 the active one
//   Space, Enter              buttons 0 and 1
//   F (held)                  pedal 0 (fluoroscopy);  C (held): pedal 1 (cine)
//   I (held)                  inject contrast: the syringe reading rises at inject_ml_per_s
// Gamepad (GLFW's standard layout, e.g. an Xbox or PlayStation pad):
//   left stick up / down      advance / retract, speed proportional to the deflection
//   right stick left / right  roll, proportional
//   LB / RB                   previous / next channel
//   A, B                      buttons 0 and 1;  X (held): pedal 0;  Y (held): pedal 1
//   right trigger             inject, rate proportional to the pull
#include <array>
#include <cstdint>

#include "vasculab/haptics/device.h"

namespace vasculab {

/// How controls map to motion. check_manual_mapping says what is accepted.
struct ManualMapping {
  int channels = 2;                  ///< instruments driven, 1..3 (default: a guidewire and a catheter)
  double insert_mm_per_s = 20.0;     ///< insertion speed at full deflection (or a held key), mm/s
  double roll_rad_per_s = 3.14159;   ///< roll speed at full deflection, rad/s
  double fast_factor = 3.0;          ///< keyboard Shift multiplies the speeds by this (>= 1)
  double deadzone = 0.15;            ///< stick and trigger deflections below this count as zero (0..0.9)
  double inject_ml_per_s = 3.0;      ///< injection rate at a held key / full trigger, ml/s
  double max_depth_mm = 1500.0;      ///< depths stay within [0, max_depth_mm]
  int64_t stale_us = 100000;         ///< a sample older than this stops all motion (the main thread hung)
  int64_t max_step_us = 50000;       ///< one poll integrates at most this long (a stalled loop cannot jump)
};

/// Throws InputError naming the field (e.g. "keyboard.channels") and what is accepted.
void check_manual_mapping(const ManualMapping& m, const char* who);

/// What the person is doing at one instant: sampled on the main thread, read by the loop.
struct ManualControls {
  int64_t sampled_us = -1;    ///< host time of the sample; -1: none yet
  bool connected = true;      ///< false: the gamepad went away or the keyboard window was closed
  double insert = 0.0;        ///< insertion speed as a multiple of insert_mm_per_s (+ advances)
  double roll = 0.0;          ///< roll speed as a multiple of roll_rad_per_s
  double inject = 0.0;        ///< injection rate as a fraction of inject_ml_per_s, 0..1
  int active_channel = 0;     ///< the channel that moves, 0-based
  uint32_t buttons = 0, pedals = 0;
};

/// The keys the keyboard device reads (true: held, or pressed since the last sample).
struct KeyboardKeys {
  bool up = false, down = false, left = false, right = false, shift = false;
  std::array<bool, 3> digit{};  ///< keys 1, 2, 3
  bool space = false, enter = false, f = false, c = false, i = false;
};

/// Controls from keys. The active channel is `current_channel` unless a digit key picks another
/// (below `m.channels`); opposite keys cancel.
ManualControls keyboard_controls(const KeyboardKeys& keys, int current_channel, const ManualMapping& m);

/// A gamepad's state in GLFW's standard layout: axes -1..1 (left x, left y (down +), right x,
/// right y, left trigger, right trigger (released -1)), buttons (A, B, X, Y, LB, RB, back, start,
/// guide, left thumb, right thumb, dpad up, right, down, left).
struct GamepadSnapshot {
  std::array<float, 6> axes{{0.f, 0.f, 0.f, 0.f, -1.f, -1.f}};
  std::array<bool, 15> buttons{};
};

/// Axis value with a dead zone: 0 for |a| <= deadzone, else sign(a)(|a| - deadzone)/(1 - deadzone),
/// so the response is continuous and reaches 1 at full deflection; clamped to [-1, 1].
double apply_deadzone(double axis, double deadzone);

/// Controls from a gamepad. LB and RB step the channel on their press edges against `previous`
/// (wrapping within m.channels); `current_channel` is the channel before this sample.
ManualControls gamepad_controls(const GamepadSnapshot& pad, const GamepadSnapshot& previous, int current_channel,
                                const ManualMapping& m);

/// What the loop side keeps between polls.
struct ManualState {
  std::array<double, kMaxDeviceChannels> depth_mm{}, roll_rad{};
  double syringe_ml = 0.0;
  int64_t last_us = -1;
  uint32_t sequence = 0;
};

/// Advances `s` to host time now_us under `c` and writes the reading: the active channel's depth
/// and roll move at the controlled speeds over the time since the last call (at most
/// m.max_step_us; none on the first call), depths clamped to [0, max_depth_mm]; the syringe
/// volume grows while injecting. A sample older than m.stale_us (or none) moves nothing and
/// reports no buttons or pedals and the dead-man released. Channels 0..m.channels-1 are present;
/// the device is homed. No allocation.
void advance_manual(const ManualMapping& m, const ManualControls& c, int64_t now_us, ManualState& s, DeviceReading& out);

}  // namespace vasculab
