// The keyboard and gamepad devices over GLFW (glfw_devices.h). GLFW stays inside this file.
#include "vasculab/haptics/glfw_devices.h"

#include <GLFW/glfw3.h>

#include <cstdlib>
#include <mutex>

#include "soft_device.h"
#include "vasculab/common/error.h"
#include "vasculab/haptics/latest_value.h"

namespace vasculab {

namespace {

// ---- GLFW's lifetime: initialised while any of our devices lives (main thread) -------------------

std::mutex g_mutex;
int g_users = 0;
std::string g_last_error;

void on_glfw_error(int code, const char* text) { g_last_error = std::to_string(code) + " " + (text ? text : ""); }

// Starts GLFW for one more user; the reason it cannot when it cannot (empty: started).
std::string glfw_acquire() {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (g_users > 0) {
    ++g_users;
    return {};
  }
  g_last_error.clear();
  glfwSetErrorCallback(on_glfw_error);
  if (glfwInit() != GLFW_TRUE) {
    const char* d = std::getenv("DISPLAY");
    return "GLFW could not start (" + (g_last_error.empty() ? std::string("no reason given") : g_last_error) +
           "); the keyboard and gamepad devices need an X display and DISPLAY is " +
           (d && *d ? "'" + std::string(d) + "'" : std::string("unset")) +
           ": run on a desktop session, or under Xvfb (xvfb-run) for a gamepad without a screen";
  }
  g_users = 1;
  return {};
}

void glfw_release() {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (g_users > 0 && --g_users == 0) glfwTerminate();
}

// the joysticks with a gamepad mapping, in id order
std::vector<int> gamepad_joysticks() {
  std::vector<int> out;
  for (int j = GLFW_JOYSTICK_1; j <= GLFW_JOYSTICK_LAST; ++j)
    if (glfwJoystickIsGamepad(j) == GLFW_TRUE) out.push_back(j);
  return out;
}

std::string seen_joysticks() {
  std::string s;
  for (int j = GLFW_JOYSTICK_1; j <= GLFW_JOYSTICK_LAST; ++j) {
    if (glfwJoystickPresent(j) != GLFW_TRUE) continue;
    const char* n = glfwGetJoystickName(j);
    s += (s.empty() ? "" : ", ") + std::string(n ? n : "?") + (glfwJoystickIsGamepad(j) == GLFW_TRUE ? "" : " (no gamepad mapping)");
  }
  return s.empty() ? "none" : s;
}

ChannelCapabilities manual_channel(const ManualMapping& m) {
  // one 1 kHz poll's motion at the base speeds
  return ChannelCapabilities{0.0, 0.0, m.insert_mm_per_s * 1e-3, m.roll_rad_per_s * 1e-3};
}

// ---- what both share: the latest sample from the main thread, integrated on the loop's -----------

class ManualDevice : public SoftDevice {
 public:
  explicit ManualDevice(const ManualMapping& m) : m_(m) {
    caps_.channels = m.channels;
    for (int c = 0; c < m.channels; ++c) caps_.channel[static_cast<size_t>(c)] = manual_channel(m);
    caps_.buttons = 2;
    caps_.force_feedback = false;
  }
  const DeviceCapabilities& capabilities() const override { return caps_; }

  bool connect() override {
    closed_ = false;
    return SoftDevice::connect();
  }

  bool poll(int64_t now_us, DeviceReading& out) override {
    if (closed_) return false;
    ManualControls c;
    if (!latest_.read(c)) c = ManualControls{};
    if (!c.connected) {
      if (state() != DeviceState::kDisconnected) {
        set_state(DeviceState::kDisconnected);
        push_event(DeviceEventKind::kUnplugged, 0, now_us);
      }
      return false;
    }
    if (state() == DeviceState::kDisconnected) {
      // plugged back in: input only, so no homing to wait for
      SoftDevice::connect();
      push_event(DeviceEventKind::kPlugged, 0, now_us);
      home();
      s_.last_us = -1;  // no motion over the time it was away
    }
    elapsed_s(now_us);  // Homing -> Ready
    advance_manual(m_, c, now_us, s_, out);
    note_reading(out);
    return true;
  }

  void close() override {
    closed_ = true;
    SoftDevice::close();
  }

 protected:
  ManualMapping m_;
  DeviceCapabilities caps_;
  LatestValue<ManualControls> latest_;  // main thread -> loop thread
  ManualState s_;                       // loop thread
  int channel_ = 0;                     // main thread: the active channel
  bool closed_ = false;                 // the host closed it (a window closed by the user is an unplug)
};

// ---- keyboard: its own small window -------------------------------------------------------------

class KeyboardDevice final : public ManualDevice {
 public:
  explicit KeyboardDevice(const ManualMapping& m) : ManualDevice(m) {
    caps_.kind = "keyboard";
    caps_.name = "keyboard (the Vasculab keyboard window must have the focus)";
    const std::string why = glfw_acquire();
    if (!why.empty()) throw RuntimeError("keyboard: " + why);
    glfwDefaultWindowHints();
    glfwWindowHint(GLFW_CLIENT_API, GLFW_NO_API);  // no drawing: the window is there for its focus
    glfwWindowHint(GLFW_RESIZABLE, GLFW_FALSE);
    window_ = glfwCreateWindow(640, 120,
                               "Vasculab keyboard device: Up/Down push/pull, Left/Right roll, Shift fast, 1-3 channel, "
                               "Space/Enter buttons, F fluoro, C cine, I inject",
                               nullptr, nullptr);
    if (!window_) {
      glfw_release();
      throw RuntimeError("keyboard: GLFW could not open the keyboard window (" + g_last_error + ")");
    }
    glfwSetInputMode(window_, GLFW_STICKY_KEYS, GLFW_TRUE);  // a tap between two samples still counts
    glfwFocusWindow(window_);
  }
  ~KeyboardDevice() override {
    close();
    if (window_) glfwDestroyWindow(window_);
    glfw_release();
  }

  void pump(int64_t now_us) override {
    if (!window_) return;
    glfwPollEvents();
    ManualControls c;
    if (glfwWindowShouldClose(window_) == GLFW_TRUE) {
      c.connected = false;
    } else {
      auto key = [&](int k) { return glfwGetKey(window_, k) == GLFW_PRESS; };
      KeyboardKeys k;
      k.up = key(GLFW_KEY_UP) || key(GLFW_KEY_W);
      k.down = key(GLFW_KEY_DOWN) || key(GLFW_KEY_S);
      k.left = key(GLFW_KEY_LEFT) || key(GLFW_KEY_A);
      k.right = key(GLFW_KEY_RIGHT) || key(GLFW_KEY_D);
      k.shift = key(GLFW_KEY_LEFT_SHIFT) || key(GLFW_KEY_RIGHT_SHIFT);
      k.digit = {key(GLFW_KEY_1), key(GLFW_KEY_2), key(GLFW_KEY_3)};
      k.space = key(GLFW_KEY_SPACE);
      k.enter = key(GLFW_KEY_ENTER) || key(GLFW_KEY_KP_ENTER);
      k.f = key(GLFW_KEY_F);
      k.c = key(GLFW_KEY_C);
      k.i = key(GLFW_KEY_I);
      c = keyboard_controls(k, channel_, m_);
      channel_ = c.active_channel;
    }
    c.sampled_us = now_us;
    latest_.publish(c);
  }

 private:
  GLFWwindow* window_ = nullptr;
};

// ---- gamepad ------------------------------------------------------------------------------------

class GamepadDevice final : public ManualDevice {
 public:
  GamepadDevice(int index, const ManualMapping& m) : ManualDevice(m) {
    caps_.kind = "gamepad";
    const std::string why = glfw_acquire();
    if (!why.empty()) throw RuntimeError("gamepad: " + why);
    glfwPollEvents();
    const std::vector<int> pads = gamepad_joysticks();
    if (index >= static_cast<int>(pads.size())) {
      const std::string seen = seen_joysticks();
      glfw_release();
      throw RuntimeError("gamepad:" + std::to_string(index) + ": " +
                         (pads.empty() ? std::string("no gamepad is connected") : std::to_string(pads.size()) + " gamepad(s) connected") +
                         " (joysticks GLFW sees: " + seen + "); connect one, or use --device keyboard");
    }
    joystick_ = pads[static_cast<size_t>(index)];
    const char* n = glfwGetGamepadName(joystick_);
    caps_.name = "gamepad " + std::string(n ? n : "?");
  }
  ~GamepadDevice() override {
    close();
    glfw_release();
  }

  void pump(int64_t now_us) override {
    glfwPollEvents();
    ManualControls c;
    GLFWgamepadstate st;
    if (glfwGetGamepadState(joystick_, &st) != GLFW_TRUE) {
      c.connected = false;
      previous_ = GamepadSnapshot{};
    } else {
      GamepadSnapshot pad;
      for (size_t a = 0; a < pad.axes.size(); ++a) pad.axes[a] = st.axes[a];
      for (size_t b = 0; b < pad.buttons.size(); ++b) pad.buttons[b] = st.buttons[b] == GLFW_PRESS;
      c = gamepad_controls(pad, previous_, channel_, m_);
      channel_ = c.active_channel;
      previous_ = pad;
    }
    c.sampled_us = now_us;
    latest_.publish(c);
  }

 private:
  int joystick_ = 0;
  GamepadSnapshot previous_;
};

}  // namespace

GlfwUser::GlfwUser(const std::string& who) {
  const std::string why = glfw_acquire();
  if (!why.empty()) throw RuntimeError(who + ": " + why);
}

GlfwUser::~GlfwUser() { glfw_release(); }

std::unique_ptr<HapticDevice> make_keyboard_device(const ManualMapping& mapping) {
  check_manual_mapping(mapping, "keyboard");
  return std::make_unique<KeyboardDevice>(mapping);
}

std::unique_ptr<HapticDevice> make_gamepad_device(int index, const ManualMapping& mapping) {
  check_manual_mapping(mapping, "gamepad");
  if (index < 0 || index >= GLFW_JOYSTICK_LAST + 1)
    throw InputError("--device", "gamepad:" + std::to_string(index) + ": the index is out of range; accepted: 0 to " +
                                     std::to_string(GLFW_JOYSTICK_LAST));
  return std::make_unique<GamepadDevice>(index, mapping);
}

std::vector<GamepadInfo> list_gamepads(std::string* why_not) {
  const std::string why = glfw_acquire();
  if (!why.empty()) {
    if (why_not) *why_not = why;
    return {};
  }
  glfwPollEvents();
  std::vector<GamepadInfo> out;
  for (int j : gamepad_joysticks()) {
    const char* n = glfwGetGamepadName(j);
    out.push_back(GamepadInfo{static_cast<int>(out.size()), j, n ? n : "?"});
  }
  glfw_release();
  return out;
}

}  // namespace vasculab
