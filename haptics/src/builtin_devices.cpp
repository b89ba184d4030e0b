// The devices that need no hardware (null, script) and the registry (builtin_devices.h).
#include "vasculab/haptics/builtin_devices.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "vasculab/common/error.h"
#include "vasculab/devices/hidapi_transport.h"
#include "vasculab/devices/libusb_transport.h"
#include "vasculab/devices/replay_transport.h"
#include "soft_device.h"
#include "vasculab/haptics/glfw_devices.h"

namespace vasculab {

namespace {

using json = nlohmann::json;

std::string at(const std::string& path, size_t i) { return path + "[" + std::to_string(i) + "]"; }

double number(const json& j, const char* key, const std::string& where, const std::string& source, bool required, double fallback) {
  if (!j.contains(key)) {
    if (required) throw InputError(source, where + "." + key + ": missing; accepted: a number");
    return fallback;
  }
  const json& v = j.at(key);
  if (!v.is_number() || !std::isfinite(v.get<double>()))
    throw InputError(source, where + "." + key + ": is " + v.dump() + "; accepted: a finite number");
  return v.get<double>();
}

class NullDevice final : public SoftDevice {
 public:
  NullDevice() {
    caps_.kind = "null";
    caps_.name = "no device";
  }
  ~NullDevice() override { close(); }
  const DeviceCapabilities& capabilities() const override { return caps_; }
  bool poll(int64_t now_us, DeviceReading& out) override {
    if (state() == DeviceState::kDisconnected) return false;
    elapsed_s(now_us);
    out = DeviceReading{};
    out.time_us = now_us;
    out.sequence = ++sequence_;
    out.homed = state() == DeviceState::kReady || state() == DeviceState::kEnabled;
    note_reading(out);
    return true;
  }

 private:
  DeviceCapabilities caps_;
  uint32_t sequence_ = 0;
};

class ScriptDevice final : public SoftDevice {
 public:
  ScriptDevice(DeviceScript script, std::string name) : script_(std::move(script)) {
    caps_.kind = "script";
    caps_.name = std::move(name);
    caps_.channels = static_cast<int>(script_.channels.size());
    for (int c = 0; c < caps_.channels; ++c) caps_.channel[c] = ChannelCapabilities{0.0, 0.0, 1e-3, 1e-4};
    caps_.buttons = 0;
    for (const ScriptButton& b : script_.buttons) caps_.buttons = std::max(caps_.buttons, b.button + 1);
  }
  ~ScriptDevice() override { close(); }
  const DeviceCapabilities& capabilities() const override { return caps_; }
  bool poll(int64_t now_us, DeviceReading& out) override {
    if (state() == DeviceState::kDisconnected) return false;
    const double t = elapsed_s(now_us);
    out = DeviceReading{};
    out.time_us = now_us;
    out.sequence = ++sequence_;
    out.homed = state() == DeviceState::kReady || state() == DeviceState::kEnabled;
    for (size_t c = 0; c < script_.channels.size(); ++c) {
      const std::vector<ScriptKey>& k = script_.channels[c];
      ChannelReading& r = out.channel[c];
      r.present = t >= k.front().t_s;
      // the key interval holding t (keys are few: a linear scan from the last one used)
      size_t& i = cursor_[c];
      while (i + 1 < k.size() && k[i + 1].t_s <= t) ++i;
      while (i > 0 && k[i].t_s > t) --i;
      if (t <= k.front().t_s || i + 1 >= k.size()) {
        const ScriptKey& e = t <= k.front().t_s ? k.front() : k.back();
        r.depth_mm = e.depth_mm;
        r.roll_rad = e.roll_rad;
      } else {
        const double w = (t - k[i].t_s) / (k[i + 1].t_s - k[i].t_s);
        r.depth_mm = k[i].depth_mm + w * (k[i + 1].depth_mm - k[i].depth_mm);
        r.roll_rad = k[i].roll_rad + w * (k[i + 1].roll_rad - k[i].roll_rad);
      }
    }
    while (button_cursor_ < script_.buttons.size() && script_.buttons[button_cursor_].t_s <= t) {
      const ScriptButton& b = script_.buttons[button_cursor_++];
      if (b.down) buttons_ |= 1u << b.button;
      else buttons_ &= ~(1u << b.button);
    }
    out.buttons = buttons_;
    note_reading(out);
    return true;
  }

 private:
  DeviceScript script_;
  DeviceCapabilities caps_;
  uint32_t sequence_ = 0, buttons_ = 0;
  std::array<size_t, kMaxDeviceChannels> cursor_{};
  size_t button_cursor_ = 0;
};

}  // namespace

double DeviceScript::duration_s() const {
  double d = 0.0;
  for (const auto& k : channels)
    if (!k.empty()) d = std::max(d, k.back().t_s);
  for (const ScriptButton& b : buttons) d = std::max(d, b.t_s);
  return d;
}

DeviceScript parse_device_script(const std::string& text, const std::string& source) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::parse_error& e) {
    throw InputError(source, std::string("not valid JSON (") + e.what() + "); accepted: a vasculab-device-script document");
  }
  if (!j.is_object() || j.value("format", std::string()) != "vasculab-device-script")
    throw InputError(source, "format: is not \"vasculab-device-script\"; accepted: a vasculab-device-script document");
  if (!j.contains("format_version") || !j["format_version"].is_number_integer() || j["format_version"].get<int>() != 1)
    throw InputError(source, "format_version: is " + (j.contains("format_version") ? j["format_version"].dump() : std::string("missing")) +
                                 "; accepted: 1");
  DeviceScript s;
  if (!j.contains("channels") || !j["channels"].is_array())
    throw InputError(source, "channels: missing or not a list; accepted: a list of up to 3 channels");
  const json& ch = j["channels"];
  if (ch.size() > static_cast<size_t>(kMaxDeviceChannels))
    throw InputError(source, "channels: has " + std::to_string(ch.size()) + " channels; accepted: at most 3");
  for (size_t c = 0; c < ch.size(); ++c) {
    const std::string where = at("channels", c);
    if (!ch[c].is_object() || !ch[c].contains("keys") || !ch[c]["keys"].is_array() || ch[c]["keys"].empty())
      throw InputError(source, where + ".keys: missing or empty; accepted: a list of at least one key");
    std::vector<ScriptKey> keys;
    const json& ks = ch[c]["keys"];
    for (size_t i = 0; i < ks.size(); ++i) {
      const std::string kw = where + "." + at("keys", i);
      if (!ks[i].is_object()) throw InputError(source, kw + ": is not an object; accepted: {\"t_s\": ..., \"depth_mm\": ..., \"roll_rad\": ...}");
      ScriptKey k;
      k.t_s = number(ks[i], "t_s", kw, source, true, 0.0);
      if (k.t_s < 0.0) throw InputError(source, kw + ".t_s: is " + ks[i]["t_s"].dump() + "; accepted: a time >= 0 s");
      if (!keys.empty() && !(k.t_s > keys.back().t_s))
        throw InputError(source, kw + ".t_s: is " + ks[i]["t_s"].dump() + ", not after the key before; accepted: increasing times");
      k.depth_mm = number(ks[i], "depth_mm", kw, source, keys.empty(), keys.empty() ? 0.0 : keys.back().depth_mm);
      k.roll_rad = number(ks[i], "roll_rad", kw, source, false, keys.empty() ? 0.0 : keys.back().roll_rad);
      keys.push_back(k);
    }
    s.channels.push_back(std::move(keys));
  }
  if (j.contains("buttons")) {
    if (!j["buttons"].is_array()) throw InputError(source, "buttons: is not a list; accepted: a list of button events");
    const json& bs = j["buttons"];
    for (size_t i = 0; i < bs.size(); ++i) {
      const std::string bw = at("buttons", i);
      if (!bs[i].is_object()) throw InputError(source, bw + ": is not an object; accepted: {\"t_s\": ..., \"button\": ..., \"down\": ...}");
      ScriptButton b;
      b.t_s = number(bs[i], "t_s", bw, source, true, 0.0);
      if (b.t_s < 0.0) throw InputError(source, bw + ".t_s: is " + bs[i]["t_s"].dump() + "; accepted: a time >= 0 s");
      if (!bs[i].contains("button") || !bs[i]["button"].is_number_integer() || bs[i]["button"].get<int>() < 0 || bs[i]["button"].get<int>() > 31)
        throw InputError(source, bw + ".button: is " + (bs[i].contains("button") ? bs[i]["button"].dump() : std::string("missing")) +
                                     "; accepted: an integer 0..31");
      b.button = bs[i]["button"].get<int>();
      if (!bs[i].contains("down") || !bs[i]["down"].is_boolean())
        throw InputError(source, bw + ".down: is " + (bs[i].contains("down") ? bs[i]["down"].dump() : std::string("missing")) + "; accepted: true or false");
      b.down = bs[i]["down"].get<bool>();
      s.buttons.push_back(b);
    }
    std::stable_sort(s.buttons.begin(), s.buttons.end(), [](const ScriptButton& a, const ScriptButton& b) { return a.t_s < b.t_s; });
  }
  return s;
}

DeviceScript load_device_script(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "cannot be read; accepted: a readable vasculab-device-script file");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_device_script(ss.str(), path);
}

std::unique_ptr<HapticDevice> make_null_device() { return std::make_unique<NullDevice>(); }

std::unique_ptr<HapticDevice> make_script_device(DeviceScript script, std::string name) {
  if (script.channels.empty() && script.buttons.empty())
    throw InputError(name, "the script has no channels and no buttons; accepted: at least one of either");
  return std::make_unique<ScriptDevice>(std::move(script), std::move(name));
}

namespace {

// the transport itself, or a recorder around it
std::unique_ptr<Transport> maybe_recorded(std::unique_ptr<Transport> t, const std::string& record_path) {
  if (record_path.empty()) return t;
  return std::make_unique<RecordingTransport>(std::move(t), record_path);
}

DeviceCapabilities protocol_capabilities(const std::string& kind, const std::string& name, int channels, double max_force_N,
                                         double max_torque_Nmm) {
  DeviceCapabilities c;
  c.kind = kind;
  c.name = name;
  c.vid = kReferenceVid;
  c.pid = kReferencePid;
  c.channels = channels;
  for (int i = 0; i < channels; ++i) c.channel[i] = ChannelCapabilities{max_force_N, max_torque_Nmm, 1e-3, 1e-6};
  c.force_feedback = true;
  c.buttons = 16;
  return c;
}

// `mock`: the emulator with the hand holding the instruments still at their start depths
EmulatorOptions still_hand() {
  EmulatorOptions o;
  o.amplitude_mm = {0.0, 0.0, 0.0};
  o.roll_amplitude_rad = 0.0;
  return o;
}

}  // namespace

EmulatorHolder::EmulatorHolder(EmulatorOptions o)
    : emulator(std::make_unique<DeviceEmulator>(std::move(o))), owned_mock(std::make_unique<MockTransport>()) {
  mock = owned_mock.get();
  mock->set_device(emulator.get());
}

EmulatorDevice::EmulatorDevice(EmulatorOptions options, const std::string& record_path)
    : EmulatorHolder(std::move(options)),
      ProtocolDevice(maybe_recorded(std::move(EmulatorHolder::owned_mock), record_path),
                     protocol_capabilities("emulator", "software device (reference protocol, mock transport)",
                                           EmulatorHolder::emulator->options().channels, EmulatorHolder::emulator->options().max_force_N,
                                           EmulatorHolder::emulator->options().max_torque_Nmm)) {}

std::unique_ptr<HapticDevice> open_device(const std::string& spec, const std::string& record_path) {
  const bool has_transport = spec == "emulator" || spec == "mock" || spec.rfind("hid:", 0) == 0 || spec.rfind("usb:", 0) == 0;
  if (!record_path.empty() && !has_transport)
    throw InputError("--record", "records a device's input reports from its transport, which '" + spec +
                                     "' does not have; accepted with: mock, emulator, hid:VID:PID[:SERIAL], usb:VID:PID");
  if (spec == "null") return make_null_device();
  if (spec == "emulator") return std::make_unique<EmulatorDevice>(EmulatorOptions{}, record_path);
  if (spec == "mock") return std::make_unique<EmulatorDevice>(still_hand(), record_path);
  if (spec.rfind("replay:", 0) == 0) {
    const std::string path = spec.substr(7);
    if (path.empty()) throw InputError("--device", "replay: needs a record file (replay:FILE)");
    ProtocolDeviceOptions o;
    o.reconnect = false;       // the record's end is the device's end
    o.home_on_connect = false; // a record takes no commands: its reports say whether it was homed
    return std::make_unique<ProtocolDevice>(std::make_unique<ReplayTransport>(path),
                                            protocol_capabilities("replay", "replay of " + path, 3, 0.0, 0.0), o);
  }
  if (spec.rfind("hid:", 0) == 0) {
    const DeviceSelector sel = parse_device_selector(spec.substr(4), "--device");
    return std::make_unique<ProtocolDevice>(maybe_recorded(std::make_unique<HidapiTransport>(sel), record_path),
                                            protocol_capabilities("hid", "HID device " + format_device_selector(sel), 3, 30.0, 1000.0));
  }
  if (spec.rfind("usb:", 0) == 0) {
    const DeviceSelector sel = parse_device_selector(spec.substr(4), "--device");
    return std::make_unique<ProtocolDevice>(maybe_recorded(std::make_unique<LibusbTransport>(sel), record_path),
                                            protocol_capabilities("usb", "USB device " + format_device_selector(sel), 3, 30.0, 1000.0));
  }
  if (spec == "keyboard") return make_keyboard_device();
  if (spec == "gamepad" || spec.rfind("gamepad:", 0) == 0) {
    int index = 0;
    if (spec != "gamepad") {
      const std::string n = spec.substr(8);
      if (n.empty() || n.size() > 2 || n.find_first_not_of("0123456789") != std::string::npos)
        throw InputError("--device", "is '" + spec + "'; accepted: gamepad or gamepad:N with N a gamepad's number (0 for the first)");
      index = std::stoi(n);
    }
    return make_gamepad_device(index);
  }
  if (spec.rfind("script:", 0) == 0) {
    const std::string path = spec.substr(7);
    if (path.empty()) throw InputError("--device", "script: needs a file (script:FILE)");
    return make_script_device(load_device_script(path), path);
  }
  throw InputError("--device", "is '" + spec +
                                   "'; accepted: null, mock, emulator, script:FILE, replay:FILE, keyboard, gamepad[:N], hid:VID:PID[:SERIAL], usb:VID:PID");
}

std::vector<DeviceListing> list_devices() {
  std::vector<DeviceListing> out;
  {
    DeviceListing l;
    l.spec = "null";
    l.description = "no device: no channels, nothing moves, no forces";
    l.capabilities = make_null_device()->capabilities();
    out.push_back(l);
  }
  {
    DeviceListing l;
    l.spec = "mock";
    l.description = "the emulator with the instruments held still: the loop and the transport alone";
    l.capabilities = EmulatorDevice(still_hand()).capabilities();
    l.capabilities.kind = "mock";
    out.push_back(l);
  }
  {
    DeviceListing l;
    l.spec = "emulator";
    l.description = "a software device speaking the reference protocol (devices/PROTOCOL.md) behind the mock transport: a hand moving two instruments";
    l.capabilities = EmulatorDevice().capabilities();
    out.push_back(l);
  }
  {
    DeviceListing l;
    l.spec = "keyboard";
    l.description = "the keyboard, through a small window of its own that needs the focus (an X display): arrows push/pull and roll, "
                    "1-3 pick the instrument; input only, no forces";
    l.capabilities.kind = "keyboard";
    l.capabilities.name = "keyboard";
    l.capabilities.channels = ManualMapping{}.channels;
    l.capabilities.buttons = 2;
    out.push_back(l);
  }
  // gamepads and hardware speaking the reference protocol, as connected now
  for (const GamepadInfo& g : list_gamepads()) {
    DeviceListing l;
    l.spec = "gamepad:" + std::to_string(g.index);
    l.description = "gamepad " + g.name + " (GLFW joystick " + std::to_string(g.joystick) + "): sticks push/pull and roll; input only";
    l.builtin = false;
    l.capabilities.kind = "gamepad";
    l.capabilities.name = "gamepad " + g.name;
    l.capabilities.channels = ManualMapping{}.channels;
    l.capabilities.buttons = 2;
    out.push_back(l);
  }
  for (const DeviceInfo& d : enumerate_hid(kReferenceVid, kReferencePid)) {
    DeviceListing l;
    l.spec = "hid:" + format_device_selector(DeviceSelector{d.vendor_id, d.product_id, d.serial});
    l.description = d.manufacturer + " " + d.product + " (" + d.path + ")";
    l.builtin = false;
    l.capabilities = protocol_capabilities("hid", d.product, 3, 30.0, 1000.0);
    l.capabilities.serial = d.serial;
    out.push_back(l);
  }
  for (const DeviceInfo& d : enumerate_usb(kReferenceVid, kReferencePid)) {
    DeviceListing l;
    l.spec = "usb:" + format_device_selector(DeviceSelector{d.vendor_id, d.product_id, {}});
    l.description = d.manufacturer + " " + d.product + " (" + d.path + ")";
    l.builtin = false;
    l.capabilities = protocol_capabilities("usb", d.product, 3, 30.0, 1000.0);
    out.push_back(l);
  }
  {
    DeviceListing l;
    l.spec = "replay:FILE";
    l.description = "device input reports recorded in a vasculab-device-record file (.vdr), played back in real time; forces not rendered";
    l.capabilities.kind = "replay";
    l.capabilities.name = "recorded device";
    out.push_back(l);
  }
  {
    DeviceListing l;
    l.spec = "script:FILE";
    l.description = "an insertion/roll/button timeline (vasculab-device-script JSON) played in real time, forces taken but not rendered";
    l.capabilities.kind = "script";
    l.capabilities.name = "scripted device";
    out.push_back(l);
  }
  return out;
}

}  // namespace vasculab
