#pragma once
// The `keyboard` and `gamepad[:N]` devices: input only (no forces), their keys and sticks read
// through GLFW (the layouts are in manual_input.h). GLFW takes input on the main thread only, so
// these devices sample it in HapticDevice::pump, which the program's main thread calls every few
// ms; poll on the loop thread reads the latest sample through a lock-free buffer. Construct, pump
// and close them on the main thread. Both need an X display.
#include <memory>
#include <string>
#include <vector>

#include "vasculab/haptics/device.h"
#include "vasculab/haptics/manual_input.h"

namespace vasculab {

/// `keyboard`: opens a small window of its own, which must have the keyboard focus (it asks for it
/// when it opens). Closing the window unplugs the device. Throws InputError for a bad mapping and
/// RuntimeError when GLFW cannot start (no X display: the message names DISPLAY and what to do) or
/// the window cannot be made.
std::unique_ptr<HapticDevice> make_keyboard_device(const ManualMapping& mapping = {});

/// `gamepad[:N]`: the N-th (0-based) connected joystick that GLFW knows a gamepad mapping for.
/// Unplugging it disconnects the device (one kUnplugged event); plugging it back in makes it Ready
/// again (kPlugged), its depths kept. Throws InputError for a bad mapping or index and RuntimeError
/// when GLFW cannot start or there is no such gamepad (naming the joysticks it does see).
std::unique_ptr<HapticDevice> make_gamepad_device(int index, const ManualMapping& mapping = {});

/// Holds GLFW initialised for its lifetime, shared with the keyboard and gamepad devices (GLFW is
/// one library-wide state: the last holder to go terminates it). Main thread only. Throws
/// RuntimeError, its message starting with `who`, when GLFW cannot start (no X display).
class GlfwUser {
 public:
  explicit GlfwUser(const std::string& who);
  ~GlfwUser();
  GlfwUser(const GlfwUser&) = delete;
  GlfwUser& operator=(const GlfwUser&) = delete;
};

/// A connected gamepad, for `vasculab devices`.
struct GamepadInfo {
  int index = 0;      ///< N in gamepad:N
  int joystick = 0;   ///< GLFW's joystick id
  std::string name;   ///< its gamepad mapping's name
};

/// The connected gamepads. Empty, with *why_not set (when given), when GLFW cannot start here.
std::vector<GamepadInfo> list_gamepads(std::string* why_not = nullptr);

}  // namespace vasculab
