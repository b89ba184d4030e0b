// `vasculab fluoro-demo BUNDLE|phantom -o DIR` (issue 10): a short fluoroscopy sequence for
// people who would rather look: live AP, a pose change, a contrast injection building a roadmap,
// then a wire advancing along the vessel on the roadmap; PNG frames and a JSON summary.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "cli_fluoro_demo.h"
#include "vasculab/common/atomic_file.h"
#include "vasculab/common/error.h"
#include "vasculab/modeller/bundle.h"
#include "vasculab/modeller/image_io.h"
#include "vasculab/modeller/phantom.h"
#include "vasculab/modeller/png_io.h"
#include "vasculab/simulator/fluoro_modes.h"
#include "vasculab/simulator/fluoro_view.h"

namespace vasculab {

namespace {

using Eigen::Vector3d;
using Json = nlohmann::json;

struct Args {
  std::string bundle, ct, out;
  int pixels = 256;
  double lao_deg = 30.0;
  bool json = false;
};

// the centreline path from the root (the widest end) along its widest branch, LPS mm
std::vector<Vector3d> main_path(const Centreline& c) {
  std::vector<Vector3d> path;
  size_t best = 0;
  double best_r = -1;
  for (size_t b = 0; b < c.branches.size(); ++b) {
    double r = 0;
    for (int32_t id : c.branches[b].nodes) r += c.nodes[static_cast<size_t>(id)].radius_mm;
    r /= std::max<size_t>(1, c.branches[b].nodes.size());
    if (c.branches[b].parent < 0 && r > best_r) best_r = r, best = b;
  }
  // a named vessel runs over several branches between junctions: follow every run of its name
  if (!c.branches.empty())
    for (const Centreline::Branch& b : c.branches)
      if (&b == &c.branches[best] || (!b.name.empty() && b.name == c.branches[best].name))
        for (int32_t id : b.nodes) {
          const Vector3d p = c.nodes[static_cast<size_t>(id)].position_mm;
          if (path.empty() || (p - path.back()).norm() > 1e-9) path.push_back(p);
        }
  return path;
}

}  // namespace

void register_fluoro_demo_command(CLI::App& app) {
  auto a = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand(
      "fluoro-demo",
      "Write a short fluoroscopy sequence as PNG frames (15 pulses/s, 8 s): live AP, a pose change to LAO, a contrast injection "
      "that builds a roadmap, then a wire advancing along the main vessel shown on the roadmap. BUNDLE is a model bundle "
      "(with --ct, the patient's CT) or the word `phantom` (the built-in phantom's CT and centreline).");
  sub->add_option("bundle", a->bundle, "a bundle folder, or `phantom`")->required();
  sub->add_option("--ct", a->ct, "the patient's CT (HU) for the background; required with a bundle");
  sub->add_option("-o,--output", a->out, "the folder for frame_NNN.png and summary.json (created)")->required();
  sub->add_option("--pixels", a->pixels, "frame width and height (default 256)")->check(CLI::Range(32, 2048));
  sub->add_option("--lao", a->lao_deg, "the second pose's LAO angle, degrees (default 30)")->check(CLI::Range(-90.0, 90.0));
  sub->add_flag("--json", a->json, "print the summary as JSON");
  sub->callback([a] {
    AnyImage ct;
    Centreline centreline;
    if (a->bundle == "phantom") {
      Phantom p = make_phantom(PhantomOptions{});
      centreline = p.centreline;
      ct = AnyImage(std::move(p.ct));
    } else {
      if (a->ct.empty()) throw InputError("--ct", "is required with a bundle (bundles hold no CT): give the patient's CT, or use `phantom`");
      const VesselModel v = load_bundle(a->bundle);
      centreline = v.centreline();
      ct = read_image(a->ct);
    }
    if (centreline.nodes.empty()) throw InputError(a->bundle, "has no centreline: the contrast needs one");
    std::filesystem::create_directories(a->out);
    FluoroViewOptions vo;
    vo.detector.width = vo.detector.height = a->pixels;
    vo.carm.detector_mm = {400.0, 400.0};
    vo.carm.isocentre_mm = volume_centre_mm(geometry_of(ct));
    FluoroView view(ct, centreline, vo);
    FluoroOptions fo;
    fo.width = fo.height = a->pixels;
    fo.pulse_rate_pps = 15.0;
    fo.roadmap_law = RoadmapLaw::kSubtracted;  // the background cancels: vessels white, the wire dark
    const FluoroModel fm = make_fluoro_model(fo);
    FluoroState fs = make_fluoro_state(fm);
    // the wire: along the main vessel from its root, advancing in the last part
    const std::vector<Vector3d> path = main_path(centreline);
    InstrumentXray wire;
    wire.outer_radius_mm = 0.45;
    wire.mu_per_mm = 1.5;
    const Vector3d inject_at = path.empty() ? centreline.nodes.front().position_mm : path[std::min<size_t>(path.size() - 1, path.size() / 6)];
    const double dt = 1e-3, end_s = 8.0;
    int written = 0;
    int64_t pose_changes = 0;
    double lao = 0.0;
    for (int k = 0; static_cast<double>(k) * dt < end_s; ++k) {
      const double t = static_cast<double>(k) * dt;
      // the script: AP live 0-2 s, LAO from 2 s; contrast 3-4.5 s (5 ml); the wire on the roadmap 5.5-8 s
      if (t >= 2.0 && lao != a->lao_deg) lao = a->lao_deg, ++pose_changes;
      view.step_contrast(t >= 3.0 && t < 4.5, inject_at, 5.0 / 1.5, 5.0, dt);
      FluoroInputs in;
      // three runs: live 0-2.9 s; the roadmap's run 3-5 s (its end makes the map); live on the map from 5.5 s
      in.fluoro_pedal = t < 2.9 || (t >= 3.0 && t < 5.0) || t >= 5.5;
      in.mode = t < 3.0 ? FluoroMode::kLive : FluoroMode::kRoadmap;
      const FluoroTick tick = advance_fluoro(fm, in, fs, t);
      if (tick.pulses == 0) continue;
      std::vector<std::vector<Vector3d>> instruments;
      if (t >= 5.5 && path.size() >= 2) {
        // the wire's tip goes from 30% to 70% of the path
        const size_t n = std::max<size_t>(2, static_cast<size_t>((0.3 + 0.4 * (t - 5.5) / 2.5) * static_cast<double>(path.size())));
        instruments.push_back(std::vector<Vector3d>(path.begin(), path.begin() + static_cast<std::ptrdiff_t>(std::min(n, path.size()))));
        std::reverse(instruments.back().begin(), instruments.back().end());
      }
      view.render(lao, 0.0, instruments, {wire}, tick.frame_index);
      // the modes work on the log image; the display window follows the pose's background
      FluoroModel shown = fm;
      shown.options.window = view.window();
      shown.options.level = view.level();
      record_fluoro_frame(shown, in, view.detector_frame().measured.data(), fs);
      char name[32];
      std::snprintf(name, sizeof name, "frame_%03d.png", written++);
      write_png_gray8(fs.display, a->pixels, a->pixels, std::filesystem::path(a->out) / name);
    }
    const Json j = {{"frames", written},
                    {"output", a->out},
                    {"pulse_rate_pps", fo.pulse_rate_pps},
                    {"fluoro_time_s", fs.counters.fluoro_time_s},
                    {"fluoro_frames", fs.counters.fluoro_frames},
                    {"dose_units", fs.counters.dose_units},
                    {"background_renders", view.background_renders()},
                    {"pose_changes", pose_changes},
                    {"roadmap_ready", fs.roadmap_phase == RoadmapPhase::kReady}};
    write_text_file(std::filesystem::path(a->out) / "summary.json", j.dump(2) + "\n");
    if (a->json) std::cout << j.dump(2) << "\n";
    else std::printf("fluoro-demo: %d frames in %s (roadmap %s)\n", written, a->out.c_str(), fs.roadmap_phase == RoadmapPhase::kReady ? "built" : "not built");
  });
}

}  // namespace vasculab
