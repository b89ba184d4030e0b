// `vasculab devices` (the devices that can be opened now) and `vasculab haptics probe` (the 1 kHz
// loop against a device, rendering a virtual spring, with injected faults).
#include "vasculab/haptics/cli.h"

#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <iostream>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <thread>

#include "vasculab/common/error.h"
#include "vasculab/haptics/builtin_devices.h"
#include "vasculab/haptics/loop.h"
#include "vasculab/haptics/runner.h"

namespace vasculab {

namespace {

using json = nlohmann::ordered_json;

json capabilities_json(const DeviceCapabilities& c) {
  json ch = json::array();
  for (int i = 0; i < c.channels; ++i)
    ch.push_back({{"max_force_N", c.channel[i].max_force_N},
                  {"max_torque_Nmm", c.channel[i].max_torque_Nmm},
                  {"depth_resolution_mm", c.channel[i].depth_resolution_mm},
                  {"roll_resolution_rad", c.channel[i].roll_resolution_rad}});
  return {{"kind", c.kind}, {"name", c.name}, {"vid", c.vid}, {"pid", c.pid}, {"serial", c.serial},
          {"channels", c.channels}, {"channel", ch}, {"force_feedback", c.force_feedback}, {"buttons", c.buttons}};
}

void register_devices(CLI::App& app) {
  auto as_json = std::make_shared<bool>(false);
  CLI::App* sub = app.add_subcommand(
      "devices", "List the devices that can be opened now (the built-in ones; the names --device takes) with their capabilities.");
  sub->add_flag("--json", *as_json, "print JSON");
  sub->callback([as_json] {
    const std::vector<DeviceListing> devices = list_devices();
    if (*as_json) {
      json list = json::array();
      for (const DeviceListing& d : devices)
        list.push_back({{"spec", d.spec}, {"description", d.description}, {"builtin", d.builtin}, {"capabilities", capabilities_json(d.capabilities)}});
      std::cout << json{{"devices", list}}.dump(2) << "\n";
      return;
    }
    for (const DeviceListing& d : devices) std::cout << d.spec << "\t" << d.description << "\n";
  });
}

// --inject FAULT@T[:DURATION]
struct Injection {
  std::string kind;            // stall, nan, unplug, garbage
  double at_s = 0.0, duration_s = -1.0;  // -1: to the end
};

Injection parse_injection(const std::string& text) {
  const std::string accepted = "; accepted: FAULT@T[:DURATION] with FAULT stall, nan, unplug or garbage, T and DURATION in s";
  const size_t at = text.find('@');
  if (at == std::string::npos) throw InputError("--inject", "is '" + text + "'" + accepted);
  Injection j;
  j.kind = text.substr(0, at);
  if (j.kind != "stall" && j.kind != "nan" && j.kind != "unplug" && j.kind != "garbage")
    throw InputError("--inject", "fault '" + j.kind + "' is unknown" + accepted);
  const std::string rest = text.substr(at + 1);
  const size_t colon = rest.find(':');
  try {
    size_t used = 0;
    const std::string t = rest.substr(0, colon);
    j.at_s = std::stod(t, &used);
    if (used != t.size()) throw std::invalid_argument(t);
    if (colon != std::string::npos) {
      const std::string d = rest.substr(colon + 1);
      j.duration_s = std::stod(d, &used);
      if (used != d.size() || !(j.duration_s > 0.0)) throw std::invalid_argument(d);
    }
  } catch (const std::exception&) {
    throw InputError("--inject", "is '" + text + "': the time or duration is not a number > 0" + accepted);
  }
  if (!(j.at_s >= 0.0) || !std::isfinite(j.at_s)) throw InputError("--inject", "is '" + text + "': the time is not >= 0" + accepted);
  return j;
}

void register_probe(CLI::App& haptics) {
  struct Args {
    std::string device;
    double seconds = 5.0, stiffness = 0.2;
    std::string inject, record;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = haptics.add_subcommand(
      "probe",
      "Run the 1 kHz haptic loop against a device, rendering a virtual spring (--stiffness N/mm) around where the device "
      "starts, published by a simulated simulation thread at 500 Hz; with --inject, a fault at T s (for DURATION s): stall "
      "(the simulation stops publishing), nan (it publishes a non-finite model), unplug (the cable; re-plugged after "
      "DURATION, which needs homing again) and garbage (every report garbled), the last two on the emulator only. Prints rate_hz, period_us_p50, period_us_p99, period_us_max, overruns, max_force_N, the "
      "faults seen and, for the injected fault, fault_to_zero_force_ms.");
  sub->add_option("--device", a->device, "the device (see `vasculab devices`)")->required();
  sub->add_option("--seconds", a->seconds, "how long to run, s")->check(CLI::Range(0.01, 3600.0));
  sub->add_option("--stiffness", a->stiffness, "the virtual spring's stiffness, N/mm")->check(CLI::Range(0.0, 10.0));
  sub->add_option("--inject", a->inject, "FAULT@T[:DURATION]: stall, nan, unplug or garbage at T s");
  sub->add_option("--record", a->record,
                  "keep the device's input reports in FILE (a vasculab-device-record .vdr, written when the run ends; play "
                  "it back with --device replay:FILE)");
  sub->add_flag("--json", a->json, "print JSON");
  sub->callback([a] {
    Injection inj;
    const bool injecting = !a->inject.empty();
    if (injecting) {
      inj = parse_injection(a->inject);
      if (inj.at_s >= a->seconds)
        throw InputError("--inject", "at " + std::to_string(inj.at_s) + " s is not within the run of --seconds " + std::to_string(a->seconds));
    }
    std::unique_ptr<HapticDevice> device = open_device(a->device, a->record);
    auto* emulated = dynamic_cast<EmulatorDevice*>(device.get());
    if (injecting && (inj.kind == "unplug" || inj.kind == "garbage") && !emulated)
      throw InputError("--inject", "fault '" + inj.kind + "' acts on a device's transport, which only the emulator lets us " +
                                       "unplug or garble; the device '" + a->device + "' accepts: stall, nan");
    if (!device->connect()) throw RuntimeError("the device '" + a->device + "' could not be connected");
    device->home();
    SafetyLimits limits;
    HapticRunner runner(*device, limits);
    SteadyClock clock;
    LoopOptions lo;
    HapticLoop loop(clock, runner, lo);
    const int64_t t0 = clock.now_us();
    loop.start();
    // the "simulation": a spring around the first reading's depths, every 2 ms
    DeviceReading r, start;
    bool have_start = false;
    const int64_t end = t0 + static_cast<int64_t>(a->seconds * 1e6);
    const int64_t inj_at = t0 + static_cast<int64_t>(inj.at_s * 1e6);
    const int64_t inj_end = inj.duration_s > 0.0 ? inj_at + static_cast<int64_t>(inj.duration_s * 1e6) : end;
    bool marked = false, ended = false;
    int64_t injected_us = 0;  // when the fault actually began (the first pass at or after its time)
    for (int64_t t = clock.now_us(); t < end; t = clock.now_us()) {
      device->pump(t);  // keyboard and gamepad sample their keys here, on the main thread
      const bool in_fault = injecting && t >= inj_at && t < inj_end;
      if (in_fault && !marked) {
        // the transport's faults first, then the mark (the runner measures from the mark)
        if (inj.kind == "unplug") emulated->mock().unplug();
        if (inj.kind == "garbage")
          emulated->mock().corrupt_next(inj.duration_s > 0.0 ? static_cast<uint32_t>(std::ceil(inj.duration_s * 1000.0)) : 1000000000u);
        runner.mark_fault(t);
        marked = true;
        injected_us = t;
      }
      if (marked && !ended && t >= inj_end && inj.duration_s > 0.0) {
        ended = true;
        if (inj.kind == "unplug") {
          emulated->emulator().power_cycle();  // it lost power with its cable: homing again
          emulated->mock().replug();
        }
      }
      if (runner.latest_reading(r)) {
        if (!have_start && r.homed) {
          start = r;
          have_start = true;
        }
        if (have_start && !(in_fault && inj.kind == "stall")) {
          LocalForceModel m;
          m.published_us = t;
          m.channels = device->capabilities().channels;
          for (int c = 0; c < m.channels; ++c) {
            m.channel[c].depth_mm = r.channel[c].depth_mm;
            m.channel[c].force_N = -a->stiffness * (r.channel[c].depth_mm - start.channel[c].depth_mm);
            m.channel[c].stiffness_N_per_mm = a->stiffness;
            if (in_fault && inj.kind == "nan") m.channel[c].force_N = std::numeric_limits<double>::quiet_NaN();
          }
          runner.publish(m);
        }
      }
      clock.sleep_until_us(t + 2000);
    }
    loop.stop();
    device->close();
    const LoopStats ls = loop.stats();
    const RunnerStats& rs = runner.stats();
    json faults = {{"device_fault_ticks", rs.device_faults},
                   {"device_state", to_string(device->state())},
                   {"nan", rs.safety.nan_count},
                   {"stale", rs.safety.stale_count},
                   {"clamped", rs.safety.clamp_count},
                   {"slew_limited", rs.safety.slew_limited_count},
                   {"passivity", rs.safety.passivity_count},
                   {"missed_readings", rs.missed_readings}};
    json j = {{"device", a->device},
              {"capabilities", capabilities_json(device->capabilities())},
              {"seconds", a->seconds},
              {"rate_hz", ls.rate_hz},
              {"period_us_p50", ls.period_us_p50},
              {"period_us_p99", ls.period_us_p99},
              {"period_us_max", ls.period_us_max},
              {"jitter_us_p99", ls.jitter_us_p99},
              {"wake_late_us_max", ls.wake_late_us_max},
              {"tick_us_max", ls.tick_us_max},
              {"overruns", ls.overruns},
              {"realtime", ls.realtime},
              {"realtime_note", ls.realtime_note},
              {"memory_locked", ls.memory_locked},
              {"max_force_N", rs.max_force_N},
              {"device_timing", {{"readings", device->timing().readings},
                                 {"rate_hz", device->timing().rate_hz},
                                 {"period_us_mean", device->timing().period_us_mean},
                                 {"jitter_us_rms", device->timing().jitter_us_rms},
                                 {"period_us_max", device->timing().period_us_max},
                                 {"overruns", device->timing().overruns}}},
              {"recorded_to", a->record.empty() ? json(nullptr) : json(a->record)},
              {"faults", faults}};
    if (injecting) {
      json f = {{"fault", inj.kind}, {"at_s", inj.at_s}};
      if (inj.duration_s > 0.0) f["duration_s"] = inj.duration_s;
      f["fault_to_zero_force_ms"] = rs.zero_force_us >= 0 && marked ? json(1e-3 * static_cast<double>(rs.zero_force_us - injected_us)) : json(nullptr);
      j["injected"] = f;
    }
    if (a->json)
      std::cout << j.dump(2) << "\n";
    else
      for (const auto& [key, v] : j.items()) std::cout << key << ": " << v.dump() << "\n";
  });
}

}  // namespace

void register_haptics_commands(CLI::App& app) {
  register_devices(app);
  CLI::App* haptics = app.add_subcommand("haptics", "The haptic loop: probe a device.");
  haptics->require_subcommand(1);
  register_probe(*haptics);
}

}  // namespace vasculab
