#pragma once
// The haptic device abstraction (issue 9, layer 3): what a device can do (capabilities), where it
// is in its lifecycle (Disconnected -> Connected -> Homing -> Ready -> Enabled, or Faulted with a
// cause), its latest inputs (per coaxial channel insertion depth and roll, buttons, pedals, analog
// inputs, the dead-man switch), the force command it takes, and its events (button edges, plug and
// unplug, faults, channels coming and going). poll/submit run on the 1 kHz loop's thread: they
// allocate nothing and never throw. Units: mm, rad, N, N mm, µs.
#include <array>
#include <cstdint>
#include <string>

namespace vasculab {

constexpr int kMaxDeviceChannels = 3;  ///< coaxial instruments a device can carry

enum class DeviceState { kDisconnected, kConnected, kHoming, kReady, kEnabled, kFaulted };
enum class DeviceFault { kNone, kTimeout, kUnplugged, kBadReport, kDeviceReported, kEmergencyStop, kNonFinite, kStale };
const char* to_string(DeviceState s);
const char* to_string(DeviceFault f);

/// One channel's limits and resolution.
struct ChannelCapabilities {
  double max_force_N = 0.0;          ///< |force| it can render, N (0: input only)
  double max_torque_Nmm = 0.0;       ///< |torque| it can render, N mm
  double depth_resolution_mm = 0.0;  ///< smallest insertion step it reports, mm
  double roll_resolution_rad = 0.0;  ///< smallest roll step it reports, rad
};

struct DeviceCapabilities {
  std::string kind;      ///< registry name: null, script, emulator, hid, usb, ...
  std::string name;      ///< human-readable
  uint16_t vid = 0, pid = 0;
  std::string serial;
  int channels = 0;      ///< 0..kMaxDeviceChannels
  std::array<ChannelCapabilities, kMaxDeviceChannels> channel{};
  bool force_feedback = false;
  int buttons = 0;       ///< button count (bits 0..buttons-1 of DeviceReading::buttons)
};

struct ChannelReading {
  bool present = false;  ///< an instrument is in this channel
  double depth_mm = 0.0, roll_rad = 0.0;
};

/// The device's inputs at one instant.
struct DeviceReading {
  int64_t time_us = 0;                  ///< host time of the reading
  uint32_t sequence = 0;                ///< the device's report counter
  std::array<ChannelReading, kMaxDeviceChannels> channel{};
  uint32_t buttons = 0, pedals = 0;     ///< bit masks
  double syringe_ml = 0.0, balloon_kPa = 0.0;
  bool deadman = true;                  ///< true: the operator holds it (forces allowed)
  bool homed = false;
};

/// What the host asks the device to render.
struct DeviceCommand {
  bool enable = false;
  std::array<double, kMaxDeviceChannels> force_N{}, torque_Nmm{};
};

enum class DeviceEventKind { kButtonPressed, kButtonReleased, kPlugged, kUnplugged, kFaulted, kChannelAdded, kChannelRemoved };
const char* to_string(DeviceEventKind k);

struct DeviceEvent {
  DeviceEventKind kind = DeviceEventKind::kButtonPressed;
  int index = 0;         ///< the button or channel; the DeviceFault for kFaulted
  int64_t time_us = 0;
};

/// How a device's readings arrive, from their host times: measured by the base over the readings
/// since the last connect. Read it on the loop's thread, or after the loop has stopped.
struct DeviceTiming {
  int64_t readings = 0;          ///< readings noted
  double rate_hz = 0.0;          ///< (readings - 1) / (last time - first time)
  double period_us_mean = 0.0;   ///< mean time between readings, µs
  double jitter_us_rms = 0.0;    ///< standard deviation of that time, µs
  int64_t period_us_max = 0;     ///< longest time between readings, µs
  int64_t overruns = 0;          ///< times between readings over 1.5 times the mean before them (a late or lost report)
};

/// A device. The base keeps the lifecycle state, the fault and a fixed-capacity event queue, and
/// turns successive readings into edge events (note_reading); implementations drive the rest.
class HapticDevice {
 public:
  virtual ~HapticDevice() = default;
  virtual const DeviceCapabilities& capabilities() const = 0;

  /// Disconnected -> Connected. False (state unchanged) when the device cannot be reached.
  virtual bool connect() = 0;
  /// Connected or Ready -> Homing; the device reports homed (DeviceReading::homed) when done, and
  /// poll then moves it to Ready. False when not connected.
  virtual bool home() = 0;
  /// Ready -> Enabled (true) or Enabled -> Ready (false); false when the state does not allow it.
  virtual bool enable_forces(bool on) = 0;
  /// The latest inputs at host time now_us into `out`; false when no new reading arrived this
  /// time (out keeps the last one). Faults move the device to Faulted. Never throws, no allocation.
  virtual bool poll(int64_t now_us, DeviceReading& out) = 0;
  /// Sends `command`; forces are sent as zero unless the device is Enabled. False when it could
  /// not be sent. Never throws, no allocation.
  virtual bool submit(const DeviceCommand& command) = 0;
  /// Sends zero force and disconnects. Safe to call twice; destructors of implementations call it.
  virtual void close() = 0;
  /// Main-thread work, called by the program's main thread every few ms at host time now_us (the
  /// loop's clock): devices whose inputs come from the window system (keyboard, gamepad: GLFW
  /// takes its input on the main thread only) sample them here, and poll() on the loop's thread
  /// reads the latest sample. Default: nothing. Never throws.
  virtual void pump(int64_t now_us) { (void)now_us; }

  DeviceState state() const { return state_; }
  DeviceFault fault() const { return fault_; }
  /// Takes the oldest event; false when there is none. Events beyond the queue's capacity (256)
  /// are dropped and counted.
  bool next_event(DeviceEvent& out);
  int64_t dropped_events() const { return dropped_events_; }
  /// Rate, jitter and overruns of the readings since the last connect (DeviceTiming).
  const DeviceTiming& timing() const { return timing_; }

 protected:
  void set_state(DeviceState s) { state_ = s; }
  /// Faulted with `cause`, one kFaulted event.
  void set_fault(DeviceFault cause, int64_t now_us);
  /// Leaves Faulted for Connected (a re-connect or re-plug: homing is needed again).
  void clear_fault() { fault_ = DeviceFault::kNone; }
  void push_event(DeviceEventKind kind, int index, int64_t time_us);
  /// Edge events from `now` against the previous reading: one press and one release per button
  /// edge, channels added and removed; and the timing of readings (timing()). The first reading
  /// after reset_edges() raises none.
  void note_reading(const DeviceReading& now);
  /// Forgets the last reading (no edges against it) and restarts the timing.
  void reset_edges() {
    have_last_ = false;
    timing_ = DeviceTiming{};
    period_m2_ = 0.0;
    first_us_ = 0;
  }

 private:
  DeviceState state_ = DeviceState::kDisconnected;
  DeviceFault fault_ = DeviceFault::kNone;
  static constexpr int kEventCapacity = 256;
  std::array<DeviceEvent, kEventCapacity> events_{};
  int head_ = 0, count_ = 0;
  int64_t dropped_events_ = 0;
  DeviceReading last_{};
  bool have_last_ = false;
  DeviceTiming timing_{};
  double period_m2_ = 0.0;  // Welford's sum of squared deviations of the periods
  int64_t first_us_ = 0;
};

}  // namespace vasculab
