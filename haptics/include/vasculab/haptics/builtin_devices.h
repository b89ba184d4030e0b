#pragma once
// Devices that need no hardware: `null` (no channels, nothing moves), `script:FILE` (an
// insertion/roll/button timeline played against the host clock) and `emulator` (the software
// device speaking the reference protocol behind the mock transport, devices/emulator.h); the
// hardware ones `hid:VID:PID[:SERIAL]` (hidapi) and `usb:VID:PID` (libusb), speaking the same
// protocol; and the registry that creates a device from its name. The timeline format, "vasculab-device-script" version 1 (JSON):
//
//   {"format": "vasculab-device-script", "format_version": 1,
//    "channels": [                       // one entry per coaxial channel, at most 3
//      {"keys": [{"t_s": 0.0, "depth_mm": 0.0, "roll_rad": 0.0},   // piecewise linear in time;
//                {"t_s": 2.0, "depth_mm": 20.0}]}],                // a missing value keeps the last
//    "buttons": [{"t_s": 1.0, "button": 0, "down": true},          // optional, any order
//                {"t_s": 1.5, "button": 0, "down": false}]}
//
// Times count from the first poll after connect. A channel is present from its first key on.
// Before the first key a channel holds the first key's values, after the last the last's.
#include <memory>
#include <string>
#include <vector>

#include "vasculab/devices/emulator.h"
#include "vasculab/haptics/device.h"
#include "vasculab/haptics/protocol_device.h"

namespace vasculab {

/// One key of a channel's timeline.
struct ScriptKey {
  double t_s = 0.0, depth_mm = 0.0, roll_rad = 0.0;
};
struct ScriptButton {
  double t_s = 0.0;
  int button = 0;
  bool down = false;
};
struct DeviceScript {
  std::vector<std::vector<ScriptKey>> channels;  ///< keys by time, per channel
  std::vector<ScriptButton> buttons;             ///< by time
  double duration_s() const;                     ///< the last key's or button's time
};

/// Parses a script (the format above). InputError naming `source` (a file name) and the field
/// (e.g. "channels[0].keys[2].t_s") for anything missing, of the wrong type, out of order or out
/// of range (times >= 0 and increasing per channel, buttons 0..31, at most 3 channels).
DeviceScript parse_device_script(const std::string& json_text, const std::string& source);
/// Reads and parses the file; InputError(path, ...) when it cannot be read.
DeviceScript load_device_script(const std::string& path);

/// A device with no channels: connects, homes at once, reads nothing, renders nothing.
std::unique_ptr<HapticDevice> make_null_device();
/// A device playing `script`: it homes at once, its inputs follow the timeline, it takes force
/// commands (kept: last_command) without rendering them.
std::unique_ptr<HapticDevice> make_script_device(DeviceScript script, std::string name);

/// The reference device's USB ids (pid.codes' test VID/PID, for development hardware).
constexpr uint16_t kReferenceVid = 0x1209, kReferencePid = 0x0001;

// the emulator and its mock are built before the protocol device and outlive it (the device's
// close talks to them)
struct EmulatorHolder {
  explicit EmulatorHolder(EmulatorOptions o);
  std::unique_ptr<DeviceEmulator> emulator;
  std::unique_ptr<MockTransport> owned_mock;  // handed to the device (or its recorder)
  MockTransport* mock = nullptr;
};

/// `emulator`: a ProtocolDevice over a MockTransport with a DeviceEmulator behind it (recorded to
/// `record_path` when not empty); mock() and emulator() let tests and `haptics probe --inject`
/// unplug it or garble its reports.
class EmulatorDevice final : private EmulatorHolder, public ProtocolDevice {
 public:
  explicit EmulatorDevice(EmulatorOptions options = {}, const std::string& record_path = {});
  ~EmulatorDevice() override { close(); }
  MockTransport& mock() { return *EmulatorHolder::mock; }
  DeviceEmulator& emulator() { return *EmulatorHolder::emulator; }
};

/// A device by its registry name: "null", "mock" (the emulator holding its instruments still),
/// "emulator", "script:FILE", "replay:FILE" (a .vdr record of input reports,
/// devices/replay_transport.h), "keyboard", "gamepad[:N]" (glfw_devices.h; open, pump and close
/// those on the main thread), "hid:VID:PID[:SERIAL]", "usb:VID:PID". InputError("--device", ...) naming the accepted names for anything else (and the
/// file's errors for a script, the selector's for hid and usb).
/// With `record_path` not empty, the device's input reports are recorded there (a .vdr file,
/// written when the device closes): InputError("--record", ...) for devices without a transport
/// (null, script, replay).
std::unique_ptr<HapticDevice> open_device(const std::string& spec, const std::string& record_path = {});

/// The devices that can be opened now, for `vasculab devices`.
struct DeviceListing {
  std::string spec;          ///< what open_device takes, e.g. "null" or "script:FILE"
  std::string description;
  bool builtin = true;
  DeviceCapabilities capabilities;  ///< of the device as listed (a script's channels depend on its file)
};
std::vector<DeviceListing> list_devices();

}  // namespace vasculab
