// `vasculab devices` (the devices that can be opened now) and, later, `vasculab haptics probe`.
#include "vasculab/haptics/cli.h"

#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "vasculab/haptics/builtin_devices.h"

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

}  // namespace

void register_haptics_commands(CLI::App& app) { register_devices(app); }

}  // namespace vasculab
