// `vasculab drr CT -o OUT.png|OUT.pfm`: one DRR of a CT in a clinical or a plastimatch-style C-arm
// pose; `vasculab bench drr`: its speed against `plastimatch drr -i exact` and on a moving C-arm.
#include "cli_drr.h"

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <sys/resource.h>
#include <unistd.h>
#include <string>
#include <vector>

#include "vasculab/common/atomic_file.h"
#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"
#include "vasculab/modeller/image_io.h"
#include "vasculab/modeller/phantom.h"
#include "vasculab/modeller/png_io.h"
#include "vasculab/modeller/preprocess.h"
#include "vasculab/simulator/carm.h"
#include "vasculab/simulator/drr.h"

namespace vasculab {

namespace {

using json = nlohmann::ordered_json;
namespace fs = std::filesystem;

// "a,b,c" -> n numbers; InputError naming the option otherwise
std::vector<double> parse_numbers(const std::string& option, const std::string& text, size_t n, const std::string& form) {
  std::vector<double> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    const double v = std::strtod(item.c_str(), &end);
    if (item.empty() || end != item.c_str() + item.size() || !std::isfinite(v))
      throw InputError(option, "\"" + text + "\" is not " + form + ": expected " + std::to_string(n) + " comma-separated numbers");
    out.push_back(v);
  }
  if (out.size() != n)
    throw InputError(option, "\"" + text + "\" is not " + form + ": expected " + std::to_string(n) + " comma-separated numbers");
  return out;
}

Vec3 parse_vec3(const std::string& option, const std::string& text) {
  const auto v = parse_numbers(option, text, 3, "x,y,z");
  return Vec3(v[0], v[1], v[2]);
}

json vec_json(const Vec3& v) { return json::array({v.x(), v.y(), v.z()}); }

json frame_json(const ProjectionFrame& f, const CArmGeometry& g) {
  return json{{"style", g.use_normal ? "plastimatch" : "clinical"},
              {"axes", g.axes == DetectorAxes::kClinical ? "clinical" : "plastimatch"},
              {"sid_mm", f.sid_mm},
              {"sad_mm", f.sad_mm},
              {"lao_deg", g.lao_deg},
              {"cranial_deg", g.cranial_deg},
              {"rotation_deg", g.rotation_deg},
              {"zoom", g.zoom},
              {"table_mm", vec_json(g.table_mm)},
              {"isocentre_mm", vec_json(f.p_isocentre_mm)},
              {"source_mm", vec_json(f.p_source_mm)},
              {"detector_centre_mm", vec_json(f.p_detector_centre_mm)},
              {"u_axis", vec_json(f.u_axis)},
              {"v_axis", vec_json(f.v_axis)},
              {"normal", vec_json(f.normal)},
              {"pixel_mm", json::array({f.du_mm, f.dv_mm})},
              {"pixels", json::array({f.width, f.height})},
              {"collimation_px", json::array({f.collimation_px[0], f.collimation_px[1], f.collimation_px[2], f.collimation_px[3]})}};
}

// ---- geometry options --------------------------------------------------------------------------

struct GeometryArgs {
  std::string sad, sid, pixels, detector_mm;                        // shared
  std::string lao, cranial, table, zoom, collimation, rotation;     // clinical
  std::string isocenter, normal, vup;                               // plastimatch-style
};

void add_geometry_options(CLI::App* sub, GeometryArgs& a) {
  sub->add_option("--sad", a.sad, "source to isocentre, mm (default 800)");
  sub->add_option("--sid", a.sid, "source to detector, mm (default 1200)");
  sub->add_option("--detector-pixels", a.pixels, "W,H: detector pixels, columns x rows (default 512,512; plastimatch's -r \"W H\")");
  sub->add_option("--detector-mm", a.detector_mm, "W,H: detector size, mm (default 300,300; plastimatch's -z \"W H\")");
  sub->add_option("--lao", a.lao, "clinical: LAO angle, degrees (negative: RAO)");
  sub->add_option("--cranial", a.cranial, "clinical: cranial angle, degrees (negative: caudal)");
  sub->add_option("--table", a.table, "clinical: x,y,z table offset, mm (the patient moves by it; default 0: isocentre at the CT's centre)");
  sub->add_option("--zoom", a.zoom, "clinical: magnification (1.5) or field size preset (48cm, 42cm, 32cm, 22cm, 16cm)");
  sub->add_option("--collimation", a.collimation, "clinical: u0,v0,u1,v1 open pixel rectangle [u0,u1) x [v0,v1)");
  sub->add_option("--rotation", a.rotation, "clinical: in-plane image rotation, degrees counter-clockwise");
  sub->add_option("--isocenter", a.isocenter, "plastimatch-style: x,y,z isocentre, LPS mm (plastimatch's -o; default 0,0,0)");
  sub->add_option("--normal", a.normal, "plastimatch-style: x,y,z from the isocentre towards the source (plastimatch's -n)");
  sub->add_option("--vup", a.vup, "plastimatch-style: x,y,z towards the detector's top row (plastimatch's --vup; default 0,0,1)");
}

double parse_double(const std::string& option, const std::string& text) {
  return parse_numbers(option, text, 1, "a number")[0];
}

CArmGeometry geometry_from(const GeometryArgs& a, const ImageGeometry& ct) {
  CArmGeometry g;
  const std::vector<std::pair<const char*, const std::string*>> clinical = {
      {"--lao", &a.lao}, {"--cranial", &a.cranial}, {"--table", &a.table},
      {"--zoom", &a.zoom}, {"--collimation", &a.collimation}, {"--rotation", &a.rotation}};
  const std::vector<std::pair<const char*, const std::string*>> plasti = {
      {"--isocenter", &a.isocenter}, {"--normal", &a.normal}, {"--vup", &a.vup}};
  std::string first_clinical, first_plasti;
  for (const auto& [name, v] : clinical)
    if (!v->empty() && first_clinical.empty()) first_clinical = name;
  for (const auto& [name, v] : plasti)
    if (!v->empty() && first_plasti.empty()) first_plasti = name;
  if (!first_clinical.empty() && !first_plasti.empty())
    throw InputError(first_plasti, "is a plastimatch-style option and " + first_clinical +
                                       " a clinical one: pose the C-arm with --lao/--cranial/--table/--zoom/--collimation/"
                                       "--rotation or with --isocenter/--normal/--vup, not both");
  if (!a.sad.empty()) g.sad_mm = parse_double("--sad", a.sad);
  if (!a.sid.empty()) g.sid_mm = parse_double("--sid", a.sid);
  if (!a.pixels.empty()) {
    const auto p = parse_numbers("--detector-pixels", a.pixels, 2, "W,H");
    for (int i = 0; i < 2; ++i) {
      if (p[i] != std::floor(p[i]) || p[i] < 1 || p[i] > 16384)
        throw InputError("--detector-pixels", "\"" + a.pixels + "\": accepted two whole numbers of pixels, 1 to 16384");
      g.detector_px[i] = static_cast<int>(p[i]);
    }
  }
  if (!a.detector_mm.empty()) {
    const auto p = parse_numbers("--detector-mm", a.detector_mm, 2, "W,H");
    g.detector_mm = {{p[0], p[1]}};
  }
  if (!first_plasti.empty()) {
    g.use_normal = true;
    g.axes = DetectorAxes::kPlastimatch;
    if (!a.isocenter.empty()) g.isocentre_mm = parse_vec3("--isocenter", a.isocenter);
    if (!a.normal.empty()) g.normal = parse_vec3("--normal", a.normal);
    if (!a.vup.empty()) g.vup = parse_vec3("--vup", a.vup);
  } else {
    g.isocentre_mm = volume_centre_mm(ct);
    if (!a.lao.empty()) g.lao_deg = parse_double("--lao", a.lao);
    if (!a.cranial.empty()) g.cranial_deg = parse_double("--cranial", a.cranial);
    if (!a.table.empty()) g.table_mm = parse_vec3("--table", a.table);
    if (!a.rotation.empty()) g.rotation_deg = parse_double("--rotation", a.rotation);
    if (!a.zoom.empty()) g.zoom = parse_zoom(a.zoom, g.detector_mm[0]);
    if (!a.collimation.empty()) {
      const auto c = parse_numbers("--collimation", a.collimation, 4, "u0,v0,u1,v1");
      for (int i = 0; i < 4; ++i) {
        if (c[i] != std::floor(c[i]) || std::abs(c[i]) > 1e6)
          throw InputError("--collimation", "\"" + a.collimation + "\": accepted four whole pixel indices u0,v0,u1,v1");
        g.collimation_px[i] = static_cast<int>(c[i]);
      }
    }
  }
  validate(g);
  return g;
}

// ---- plastimatch as a subprocess ---------------------------------------------------------------

// CPU seconds used so far by this process (all threads) or by its finished children
double cpu_s(int who) {
  rusage u{};
  getrusage(who, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

struct PlastimatchRun {
  double wall_s = 0.0, cpu_s = 0.0;
  double reported_total_s = NAN, reported_io_s = NAN;
  DrrImage image;
};

std::string vec_arg(const Vec3& v) {
  return "\"" + format_number(v.x(), 17) + " " + format_number(v.y(), 17) + " " + format_number(v.z(), 17) + "\"";
}

// runs `plastimatch drr -i exact` on `mha` in pose g (plastimatch-style) and reads its PFM back
PlastimatchRun run_plastimatch(const fs::path& mha, const CArmGeometry& g, const fs::path& dir, int threads) {
  const std::string cmd = "OMP_NUM_THREADS=" + std::to_string(threads) + " plastimatch drr -i exact -t pfm --sad " +
                          format_number(g.sad_mm, 17) + " --sid " + format_number(g.sid_mm, 17) + " -r \"" +
                          std::to_string(g.detector_px[0]) + " " + std::to_string(g.detector_px[1]) + "\" -z \"" +
                          format_number(g.detector_mm[0] / g.zoom, 17) + " " + format_number(g.detector_mm[1] / g.zoom, 17) +
                          "\" -o " + vec_arg(g.isocentre_mm - g.table_mm) + " -n " + vec_arg(g.normal) + " --vup " +
                          vec_arg(g.vup) + " -O '" + (dir / "plastimatch_").string() + "' '" + mha.string() + "' 2>&1";
  PlastimatchRun r;
  const auto t0 = std::chrono::steady_clock::now();
  const double c0 = cpu_s(RUSAGE_CHILDREN);
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) throw RuntimeError("cannot start plastimatch");
  std::string out;
  char buf[4096];
  while (size_t k = std::fread(buf, 1, sizeof buf, p)) out.append(buf, k);
  const int rc = pclose(p);
  r.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.cpu_s = cpu_s(RUSAGE_CHILDREN) - c0;
  if (rc != 0) throw RuntimeError("plastimatch drr failed (" + cmd + "): " + out);
  auto reported = [&](const std::string& key) {
    const size_t at = out.rfind(key);
    return at == std::string::npos ? NAN : std::atof(out.c_str() + at + key.size());
  };
  r.reported_total_s = reported("Total time:");
  r.reported_io_s = reported("I/O time:");
  r.image = read_pfm((dir / "plastimatch_0000.pfm").string());
  return r;
}

// normalised cross-correlation and the least-squares scale s (b ~ s a) of two images
std::pair<double, double> ncc_and_scale(const DrrImage& a, const DrrImage& b) {
  double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
  const size_t n = a.line_integral.size();
  for (size_t i = 0; i < n; ++i) {
    const double x = a.line_integral[i], y = b.line_integral[i];
    sa += x, sb += y, saa += x * x, sbb += y * y, sab += x * y;
  }
  const double cov = sab - sa * sb / n, va = saa - sa * sa / n, vb = sbb - sb * sb / n;
  return {cov / std::sqrt(va * vb), saa > 0 ? sab / saa : NAN};
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

void print(const json& j, bool as_json) {
  if (as_json)
    std::cout << j.dump(2) << "\n";
  else
    for (const auto& [key, v] : j.items()) std::cout << key << ": " << v.dump() << "\n";
}

}  // namespace

void register_drr_command(CLI::App& app) {
  struct Args {
    std::string ct, out, hu_mode = "physical", algorithm = "exact";
    int threads = 2;
    bool json = false;
    GeometryArgs geo;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand(
      "drr",
      "A digitally reconstructed radiograph of CT (read as HU) on a C-arm (simulator/FLUORO.md). Pose it clinically "
      "(--lao --cranial --table --zoom --collimation --rotation; zero pose AP, isocentre at the CT's centre) or "
      "plastimatch-style (--isocenter --normal --vup, each meaning what plastimatch drr's -o -n --vup mean), sharing "
      "--sad --sid --detector-pixels --detector-mm. OUT.pfm holds the line integrals of mu (float32, rows top first as "
      "plastimatch writes them; plastimatch's values are ours / 10); OUT.png a display picture, attenuation dark.");
  sub->add_option("ct", a->ct, "the CT volume (any readable image; values taken as HU)")->required();
  sub->add_option("-o,--output", a->out, "OUT.png (display) or OUT.pfm (line integrals)")->required();
  sub->add_option("--hu-mode", a->hu_mode, "physical (bilinear at 60 keV) or plastimatch (0.022 (1 + HU/1000) /mm above -800 HU)");
  sub->add_option("--algorithm", a->algorithm, "exact (voxel traversal) or trilinear (one sample per slice along the ray)");
  sub->add_option("--threads", a->threads, "threads (default 2)");
  sub->add_flag("--json", a->json, "print the time taken and the geometry as JSON");
  add_geometry_options(sub, a->geo);
  sub->callback([a] {
    const std::string ext = lower_extension(a->out);
    if (ext != ".png" && ext != ".pfm") throw InputError("-o", "\"" + a->out + "\": accepted an output ending .png or .pfm");
    if (a->threads < 1 || a->threads > 256) throw InputError("--threads", std::to_string(a->threads) + ": accepted 1 to 256");
    const HuMode mode = parse_hu_mode(a->hu_mode);
    DrrOptions o;
    o.algorithm = parse_drr_algorithm(a->algorithm);
    o.threads = a->threads;
    const AnyImage ct = read_image(a->ct);
    const CArmGeometry g = geometry_from(a->geo, geometry_of(ct));
    AtomicOutput probe(a->out);  // refuses a missing folder before any work
    const auto t0 = std::chrono::steady_clock::now();
    const AttenuationVolume mu = make_attenuation_volume(ct, mode);
    const auto t1 = std::chrono::steady_clock::now();
    const ProjectionFrame f = resolve(g);
    DrrImage img;
    render_drr(mu, f, o, img);
    const auto t2 = std::chrono::steady_clock::now();
    if (ext == ".pfm")
      write_pfm(img, a->out);
    else
      write_png_gray8(drr_display_gray8(img), img.width, img.height, a->out);
    float lo = INFINITY, hi = -INFINITY;
    for (float l : img.line_integral)
      if (std::isfinite(l)) lo = std::min(lo, l), hi = std::max(hi, l);
    json j = {{"output", a->out},
              {"convert_ms", std::chrono::duration<double, std::milli>(t1 - t0).count()},
              {"render_ms", std::chrono::duration<double, std::milli>(t2 - t1).count()},
              {"hu_mode", a->hu_mode},
              {"algorithm", a->algorithm},
              {"threads", a->threads},
              {"line_integral_min", lo},
              {"line_integral_max", hi},
              {"geometry", frame_json(f, g)}};
    if (a->json)
      std::cout << j.dump(2) << "\n";
    else
      std::cout << "wrote " << a->out << " (" << img.width << "x" << img.height << ", render "
                << format_number(j["render_ms"].get<double>(), 4) << " ms)\n";
  });
}

void register_drr_bench(CLI::App& bench) {
  struct Args {
    std::string ct;
    int pixels = 512, threads = 2, frames = 12;
    bool json = false, no_plastimatch = false;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = bench.add_subcommand(
      "drr",
      "Time DRRs in one run: (a) ours, exact, --pixels square detector, --threads threads, AP plastimatch-style pose "
      "(SAD 1000, SID 1500, 400 mm detector, isocentre at the CT's centre) on the 512x512x400 phantom (1 mm) or --ct; (b) "
      "`plastimatch drr -i exact` on the same input and pose as a subprocess (its wall and CPU time, and the total it "
      "prints, which excludes reading the file), and the ratios; (c) a moving C-arm: full re-renders (exact and trilinear) of the CT resampled to 1.5 mm over --frames "
      "poses, median per frame. CPU times (all threads) are printed beside wall times: on a busy machine CPU time / "
      "threads is what the wall time would be on free cores.");
  sub->add_option("--ct", a->ct, "a CT instead of the phantom");
  sub->add_option("--pixels", a->pixels, "detector pixels per side")->check(CLI::Range(16, 4096));
  sub->add_option("--threads", a->threads, "our threads (plastimatch gets as many OpenMP threads)")->check(CLI::Range(1, 256));
  sub->add_option("--frames", a->frames, "moving C-arm poses")->check(CLI::Range(2, 1000));
  sub->add_flag("--no-plastimatch", a->no_plastimatch, "skip (b)");
  sub->add_flag("--json", a->json, "print JSON");
  sub->callback([a] {
    using clock = std::chrono::steady_clock;
    auto ms_since = [](clock::time_point t) { return std::chrono::duration<double, std::milli>(clock::now() - t).count(); };
    json j;
    AnyImage ct;
    auto t = clock::now();
    if (a->ct.empty()) {
      PhantomOptions po;
      po.size = {{512, 512, 400}};
      ct = make_phantom(po).ct;
      j["input"] = "phantom 512x512x400, 1 mm";
    } else {
      ct = read_image(a->ct);
      j["input"] = a->ct;
    }
    j["input_ms"] = ms_since(t);
    const ImageGeometry& cg = geometry_of(ct);
    CArmGeometry g;
    g.use_normal = true;
    g.axes = DetectorAxes::kPlastimatch;
    g.sad_mm = 1000.0;
    g.sid_mm = 1500.0;
    g.detector_px = {{a->pixels, a->pixels}};
    g.detector_mm = {{400.0, 400.0}};
    g.isocentre_mm = volume_centre_mm(cg);
    g.normal = Vec3(0.0, 1.0, 0.0);
    g.vup = Vec3(0.0, 0.0, 1.0);
    DrrOptions o;
    o.threads = a->threads;
    // (a) ours
    t = clock::now();
    const AttenuationVolume mu = make_attenuation_volume(ct, HuMode::kPlastimatch);
    j["convert_ms"] = ms_since(t);
    const ProjectionFrame f = resolve(g);
    DrrImage ours;
    std::vector<double> runs, cpu;
    for (int k = 0; k < 3; ++k) {
      t = clock::now();
      const double c0 = cpu_s(RUSAGE_SELF);
      render_drr(mu, f, o, ours);
      runs.push_back(ms_since(t));
      cpu.push_back(1000.0 * (cpu_s(RUSAGE_SELF) - c0));
    }
    j["ours_exact_ms"] = median(runs);
    j["ours_exact_cpu_ms"] = median(cpu);
    j["ours_threads"] = a->threads;
    // (b) plastimatch
    if (!a->no_plastimatch) {
      const fs::path dir = fs::temp_directory_path() / ("vasculab_bench_drr_" + std::to_string(::getpid()));
      fs::create_directories(dir);
      try {
        // the ITK writer's uncompressed .mha, as plastimatch reads it fastest
        write_image(ct, dir / "ct.mha");
        const PlastimatchRun p = run_plastimatch(dir / "ct.mha", g, dir, a->threads);
        j["plastimatch_wall_ms"] = 1000.0 * p.wall_s;
        j["plastimatch_cpu_ms"] = 1000.0 * p.cpu_s;
        j["plastimatch_reported_total_ms"] = 1000.0 * p.reported_total_s;
        j["plastimatch_reported_io_ms"] = 1000.0 * p.reported_io_s;
        j["speedup_vs_plastimatch_wall"] = 1000.0 * p.wall_s / median(runs);
        j["speedup_vs_plastimatch_reported_total"] = 1000.0 * p.reported_total_s / median(runs);
        j["cpu_ratio_plastimatch_over_ours"] = 1000.0 * p.cpu_s / median(cpu);
        if (p.image.width == ours.width && p.image.height == ours.height) {
          const auto [ncc, scale] = ncc_and_scale(ours, p.image);
          j["ncc_vs_plastimatch"] = ncc;
          j["plastimatch_over_ours_scale"] = scale;
        }
      } catch (...) {
        fs::remove_all(dir);
        throw;
      }
      fs::remove_all(dir);
    }
    // (c) moving C-arm on the CT at 1.5 mm
    t = clock::now();
    ResampleOptions ro;
    ro.spacing_mm = Vec3::Constant(1.5);
    const AttenuationVolume mu15 = make_attenuation_volume(resample(ct, ro), HuMode::kPhysical);
    j["resample_ms"] = ms_since(t);
    j["moving_grid"] = json::array({mu15.geometry.size[0], mu15.geometry.size[1], mu15.geometry.size[2]});
    for (const DrrAlgorithm alg : {DrrAlgorithm::kExact, DrrAlgorithm::kTrilinear}) {
      DrrOptions mo = o;
      mo.algorithm = alg;
      DrrRenderer r(mu15, mo);
      CArmGeometry c;
      c.detector_px = {{a->pixels, a->pixels}};
      c.isocentre_mm = volume_centre_mm(mu15.geometry);
      std::vector<double> frame_ms, frame_cpu_ms;
      for (int k = 0; k < a->frames; ++k) {
        c.lao_deg = -40.0 + 80.0 * k / (a->frames - 1);
        c.cranial_deg = 20.0 * std::sin(0.7 * k);
        c.table_mm = Vec3(3.0 * k, 0.0, -2.0 * k);
        t = clock::now();
        const double c0 = cpu_s(RUSAGE_SELF);
        r.render(c);
        frame_ms.push_back(ms_since(t));
        frame_cpu_ms.push_back(1000.0 * (cpu_s(RUSAGE_SELF) - c0));
      }
      const std::string name = alg == DrrAlgorithm::kExact ? "exact" : "trilinear";
      j["moving_" + name + "_frame_ms_median"] = median(frame_ms);
      j["moving_" + name + "_frame_ms_max"] = *std::max_element(frame_ms.begin(), frame_ms.end());
      j["moving_" + name + "_frame_cpu_ms_median"] = median(frame_cpu_ms);
    }
    j["moving_frames"] = a->frames;
    j["pixels"] = a->pixels;
    print(j, a->json);
  });
}

}  // namespace vasculab
