// The keyboard and gamepad devices through GLFW, on a private Xvfb: keys pressed with the X test
// extension (XTest, loaded at run time) move the instruments as the layout says; no display and no
// gamepad give clear errors.
#include "vasculab/haptics/glfw_devices.h"

#include <dlfcn.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <optional>
#include <thread>

#include "vasculab/common/error.h"
#include "vasculab/common/private_display.h"
#include "vasculab/haptics/builtin_devices.h"

// Xlib last: its macros (None, Bool, True, Status, ...) would break the headers above
#include <X11/Xlib.h>
#include <X11/keysym.h>
#undef None
#undef Status
#undef True
#undef False

namespace vasculab {
namespace {

// DISPLAY set aside for one test (so a test never types into a desktop), restored after
class SetDisplayAside {
 public:
  SetDisplayAside() {
    if (const char* d = std::getenv("DISPLAY")) saved_ = d;
    unsetenv("DISPLAY");
  }
  ~SetDisplayAside() {
    if (saved_) setenv("DISPLAY", saved_->c_str(), 1);
    else unsetenv("DISPLAY");
  }

 private:
  std::optional<std::string> saved_;
};

// key presses through XTest, as a person would type into the focused window
class FakeKeys {
 public:
  FakeKeys() {
    lib_ = dlopen("libXtst.so.6", RTLD_NOW);
    if (lib_) fake_ = reinterpret_cast<Fn>(dlsym(lib_, "XTestFakeKeyEvent"));
    dpy_ = XOpenDisplay(nullptr);
  }
  ~FakeKeys() {
    if (dpy_) XCloseDisplay(dpy_);
    if (lib_) dlclose(lib_);
  }
  bool ok() const { return fake_ && dpy_; }
  void key(KeySym sym, bool down) {
    fake_(dpy_, XKeysymToKeycode(dpy_, sym), down ? 1 : 0, 0);
    XFlush(dpy_);
  }

 private:
  using Fn = int (*)(Display*, unsigned int, int, unsigned long);  // Bool is int
  void* lib_ = nullptr;
  Fn fake_ = nullptr;
  Display* dpy_ = nullptr;
};

// pumps and polls on a fake clock, 10 ms a step, until `done` or 2 s of real time
template <class Done>
bool pump_until(HapticDevice& d, int64_t& t_us, DeviceReading& r, Done done) {
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(2);
  while (std::chrono::steady_clock::now() < give_up) {
    t_us += 10000;
    d.pump(t_us);
    d.poll(t_us, r);
    if (done(r)) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return false;
}

TEST(GlfwDevices, WithoutADisplayTheErrorSaysWhatToDo) {
  SetDisplayAside aside;
  try {
    make_keyboard_device();
    FAIL() << "opened a keyboard without a display";
  } catch (const RuntimeError& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("keyboard: GLFW could not start"), std::string::npos) << w;
    EXPECT_NE(w.find("need an X display and DISPLAY is unset"), std::string::npos) << w;
  }
  std::string why;
  EXPECT_TRUE(list_gamepads(&why).empty());
  EXPECT_NE(why.find("X display"), std::string::npos) << why;
}

TEST(GlfwDevices, KeysMoveTheActiveInstrumentAndButtonsGiveOneEventPerEdge) {
  SetDisplayAside aside;
  std::optional<PrivateDisplay> x;
  try {
    x.emplace("keyboard test");
  } catch (const RuntimeError& e) {
    GTEST_SKIP() << e.what();
  }
  FakeKeys keys;
  if (!keys.ok()) GTEST_SKIP() << "the X test extension (libXtst.so.6, Debian package libxtst6) is not available to type keys";
  std::unique_ptr<HapticDevice> d = open_device("keyboard");
  EXPECT_EQ(d->capabilities().kind, "keyboard");
  EXPECT_EQ(d->capabilities().channels, 2);
  EXPECT_FALSE(d->capabilities().force_feedback);
  ASSERT_TRUE(d->connect());
  ASSERT_TRUE(d->home());
  int64_t t = 0;
  DeviceReading r;
  ASSERT_TRUE(pump_until(*d, t, r, [&](const DeviceReading& rr) { return rr.homed && rr.deadman; }));
  EXPECT_EQ(d->state(), DeviceState::kReady);
  EXPECT_EQ(r.channel[0].depth_mm, 0.0);

  // Up held: channel 0 advances at 20 mm/s of the device's clock
  keys.key(XK_Up, true);
  ASSERT_TRUE(pump_until(*d, t, r, [](const DeviceReading& rr) { return rr.channel[0].depth_mm > 0.0; }));
  double before = r.channel[0].depth_mm;
  t += 10000;
  d->pump(t);
  d->poll(t, r);
  EXPECT_NEAR(r.channel[0].depth_mm - before, 20.0 * 0.01, 1e-9);
  keys.key(XK_Up, false);
  ASSERT_TRUE(pump_until(*d, t, r, [&](const DeviceReading& rr) {
    const bool still = rr.channel[0].depth_mm == before;
    before = rr.channel[0].depth_mm;
    return still;
  }));
  const double ch0 = r.channel[0].depth_mm;

  // 2 picks the catheter; Up then moves it alone
  keys.key(XK_2, true);
  keys.key(XK_2, false);
  keys.key(XK_Up, true);
  ASSERT_TRUE(pump_until(*d, t, r, [](const DeviceReading& rr) { return rr.channel[1].depth_mm > 0.0; }));
  keys.key(XK_Up, false);
  EXPECT_EQ(r.channel[0].depth_mm, ch0);

  // Space: exactly one press and one release
  DeviceEvent e;
  while (d->next_event(e)) {
  }
  keys.key(XK_space, true);
  ASSERT_TRUE(pump_until(*d, t, r, [](const DeviceReading& rr) { return rr.buttons == 1u; }));
  keys.key(XK_space, false);
  ASSERT_TRUE(pump_until(*d, t, r, [](const DeviceReading& rr) { return rr.buttons == 0u; }));
  int presses = 0, releases = 0;
  while (d->next_event(e)) {
    presses += e.kind == DeviceEventKind::kButtonPressed && e.index == 0;
    releases += e.kind == DeviceEventKind::kButtonReleased && e.index == 0;
  }
  EXPECT_EQ(presses, 1);
  EXPECT_EQ(releases, 1);

  // forces are taken and not rendered; closing twice is safe
  DeviceCommand c;
  c.enable = true;
  c.force_N[0] = 1.0;
  EXPECT_TRUE(d->submit(c));
  d->close();
  d->close();
  EXPECT_EQ(d->state(), DeviceState::kDisconnected);
  EXPECT_FALSE(d->poll(t + 10000, r));
}

TEST(GlfwDevices, NoGamepadIsAClearError) {
  SetDisplayAside aside;
  std::optional<PrivateDisplay> x;
  try {
    x.emplace("gamepad test");
  } catch (const RuntimeError& e) {
    GTEST_SKIP() << e.what();
  }
  if (!list_gamepads().empty()) GTEST_SKIP() << "this machine has a gamepad connected";
  try {
    open_device("gamepad");
    FAIL() << "opened a gamepad that is not there";
  } catch (const RuntimeError& e) {
    EXPECT_NE(std::string(e.what()).find("gamepad:0: no gamepad is connected"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("use --device keyboard"), std::string::npos) << e.what();
  }
}

TEST(GlfwDevices, ABadGamepadNumberIsBadInput) {
  for (const char* spec : {"gamepad:", "gamepad:x", "gamepad:-1", "gamepad:123"}) {
    try {
      open_device(spec);
      ADD_FAILURE() << spec;
    } catch (const InputError& e) {
      EXPECT_EQ(e.subject(), "--device") << spec;
    } catch (const RuntimeError& e) {
      ADD_FAILURE() << spec << ": " << e.what();
    }
  }
}

}  // namespace
}  // namespace vasculab
