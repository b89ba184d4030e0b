#pragma once
// The lifecycle shared by the devices without force hardware (null, script, keyboard, gamepad):
// connect at once, home at the next poll, enable when ready, keep the last command unrendered.
#include "vasculab/haptics/device.h"

namespace vasculab {

// common lifecycle of the devices without hardware: connect, home at once, enable when ready
class SoftDevice : public HapticDevice {
 public:
  bool connect() override {
    if (state() == DeviceState::kDisconnected || state() == DeviceState::kFaulted) {
      clear_fault();
      set_state(DeviceState::kConnected);
      reset_edges();
      t0_us_ = -1;
    }
    return true;
  }
  bool home() override {
    if (state() != DeviceState::kConnected && state() != DeviceState::kReady) return false;
    set_state(DeviceState::kHoming);  // done at the next poll
    return true;
  }
  bool enable_forces(bool on) override {
    if (on && state() == DeviceState::kReady) set_state(DeviceState::kEnabled);
    else if (!on && state() == DeviceState::kEnabled) set_state(DeviceState::kReady);
    else return false;
    return true;
  }
  bool submit(const DeviceCommand& c) override {
    if (state() == DeviceState::kDisconnected) return false;
    last_command = c;
    if (state() != DeviceState::kEnabled) {
      last_command.enable = false;
      last_command.force_N.fill(0.0);
      last_command.torque_Nmm.fill(0.0);
    }
    return true;
  }
  void close() override {
    if (state() == DeviceState::kDisconnected) return;
    last_command = DeviceCommand{};  // zero force
    set_state(DeviceState::kDisconnected);
  }
  DeviceCommand last_command;

 protected:
  // the time since the first poll after connect, s; moves Homing to Ready
  double elapsed_s(int64_t now_us) {
    if (t0_us_ < 0) t0_us_ = now_us;
    if (state() == DeviceState::kHoming) set_state(DeviceState::kReady);
    return 1e-6 * static_cast<double>(now_us - t0_us_);
  }
  int64_t t0_us_ = -1;
};

}  // namespace vasculab
