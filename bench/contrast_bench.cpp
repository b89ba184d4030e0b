// The fluoroscopy frame's per-frame work on one core: compose_frame at 512 x 512 (cached
// background + instruments + 6 contrast-weighted images, noise, blur 0.7 px, log, display) for
// each noise model; the analytic instrument image of a 5F catheter with a 0.035" wire inside
// under a 512 x 512 pinhole camera; and the contrast step on the phantom's ground-truth
// centreline (aortic inlet root, injection in the left renal) per 1/30 s frame and per 1 ms step.
#include <benchmark/benchmark.h>

#include <cmath>
#include <vector>

#include "vasculab/modeller/phantom.h"
#include "vasculab/simulator/contrast.h"
#include "vasculab/simulator/detector.h"
#include "vasculab/simulator/fluoro_modes.h"
#include "vasculab/simulator/instrument_xray.h"

namespace {

using namespace vasculab;

constexpr int kSize = 512;

// smooth background around L = 4 and six blobby path-length images (mm) of a few vessels each
struct FrameImages {
  std::vector<float> background, instruments;
  std::vector<std::vector<float>> contrast;
  FrameImages() : background(kSize * kSize), instruments(kSize * kSize, 0.0f), contrast(6) {
    for (int y = 0; y < kSize; ++y)
      for (int x = 0; x < kSize; ++x)
        background[static_cast<size_t>(y * kSize + x)] = 4.0f + 0.8f * std::sin(x / 40.0f) * std::cos(y / 55.0f);
    for (int k = 0; k < 6; ++k) {
      contrast[static_cast<size_t>(k)].assign(kSize * kSize, 0.0f);
      const double cx = 80 + 60 * k, w = 6 + k;
      for (int y = 0; y < kSize; ++y)
        for (int x = 0; x < kSize; ++x) {
          const double d = std::abs(x - cx - 30 * std::sin(y / 60.0));
          if (d < w) contrast[static_cast<size_t>(k)][static_cast<size_t>(y * kSize + x)] = static_cast<float>(2.0 * std::sqrt(w * w - d * d) * 0.35);
        }
    }
    for (int y = 100; y < 400; ++y)
      for (int x = 250; x < 254; ++x) instruments[static_cast<size_t>(y * kSize + x)] = 0.2f;
  }
};

void BM_ComposeFrame512(benchmark::State& state) {
  static const FrameImages img;
  DetectorOptions o;
  o.width = o.height = kSize;
  o.noise = static_cast<DetectorNoise>(state.range(0));
  o.blur_sigma_px = 0.7;
  const Detector d = make_detector(o);
  DetectorFrame f = make_detector_frame(d);
  WeightedImage extra[6];
  for (int k = 0; k < 6; ++k) extra[k] = {img.contrast[static_cast<size_t>(k)].data(), 0.43f * 0.1f * (k + 1)};
  FrameInputs in;
  in.background = img.background.data();
  in.extra = extra;
  in.extra_count = 6;
  in.instruments = img.instruments.data();
  uint64_t frame = 0;
  for (auto _ : state) {
    compose_frame(d, in, frame++, f);
    benchmark::DoNotOptimize(f.display.data());
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_ComposeFrame512)->Arg(0)->Arg(1)->Arg(2)->ArgName("noise")->Unit(benchmark::kMillisecond);

// compose, then the fluoroscopy mode bookkeeping (roadmap overlay) on the same frame
void BM_ComposeAndRoadmap512(benchmark::State& state) {
  static const FrameImages img;
  DetectorOptions o;
  o.width = o.height = kSize;
  const Detector d = make_detector(o);
  DetectorFrame f = make_detector_frame(d);
  FluoroOptions fo;
  fo.pulse_rate_pps = 30.0;
  fo.cine_capacity_frames = 0;
  const FluoroModel fm = make_fluoro_model(fo);
  FluoroState fs = make_fluoro_state(fm);
  FluoroInputs fin;
  fin.fluoro_pedal = true;
  fin.mode = FluoroMode::kRoadmap;
  WeightedImage extra[6];
  for (int k = 0; k < 6; ++k) extra[k] = {img.contrast[static_cast<size_t>(k)].data(), 0.05f * (k + 1)};
  FrameInputs in;
  in.background = img.background.data();
  in.extra = extra;
  in.extra_count = 6;
  in.instruments = img.instruments.data();
  double t = 0.0;
  int64_t iteration = 0;
  for (auto _ : state) {
    // one pulse per iteration, the first run building the map, later ones on it
    const FluoroTick tick = advance_fluoro(fm, fin, fs, t);
    t += 1.0 / 30.0;
    if (tick.pulses) {
      in.photons_per_pixel = tick.photons_per_pixel;
      compose_frame(d, in, tick.frame_index, f);
      record_fluoro_frame(fm, fin, f.measured.data(), fs);
    }
    fin.fluoro_pedal = ++iteration != 5;  // a gap after 5 frames ends the building run

    benchmark::DoNotOptimize(fs.display.data());
  }
}
BENCHMARK(BM_ComposeAndRoadmap512)->Unit(benchmark::kMillisecond);

// a C-arm-like pinhole: source 700 mm before the isocentre, detector 500 mm behind it, 0.6 mm pixels
PinholeCamera carm_like_camera() {
  const double f = 1200.0 / 0.6, c = 255.5;
  Eigen::Matrix3d K;
  K << f, 0, c, 0, f, c, 0, 0, 1;
  Eigen::Matrix<double, 3, 4> Rt;
  Rt << 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 700;
  return make_pinhole_camera(K * Rt, kSize, kSize);
}

void BM_InstrumentImage512(benchmark::State& state) {
  const PinholeCamera cam = carm_like_camera();
  // 400 mm of catheter at 2 mm nodes winding up through the field, the wire 20 mm beyond its tip
  std::vector<Vec3> cath, wire;
  for (int k = 0; k <= 200; ++k) {
    const double s = 2.0 * k;
    cath.push_back(Vec3(20.0 * std::sin(s / 50.0), -250.0 + s, 10.0 * std::cos(s / 70.0)));
  }
  for (int k = 0; k <= 210; ++k) {
    const double s = 2.0 * k;
    wire.push_back(Vec3(20.0 * std::sin(s / 50.0), -250.0 + s, 10.0 * std::cos(s / 70.0)));
  }
  InstrumentXray catheter;
  catheter.outer_radius_mm = 0.83;  // 5F
  catheter.inner_radius_mm = 0.53;
  catheter.mu_per_mm = 0.08;
  catheter.bands = {{2.0, 3.0, 5.0, false}};
  InstrumentXray guidewire;
  guidewire.outer_radius_mm = 0.45;  // 0.035"
  guidewire.mu_per_mm = 0.6;
  guidewire.bands = {{0.0, 30.0, 1.5, true}};
  std::vector<float> image(static_cast<size_t>(kSize * kSize));
  for (auto _ : state) {
    std::fill(image.begin(), image.end(), 0.0f);
    accumulate_instrument(catheter, cath.data(), cath.size(), cam, image.data());
    accumulate_instrument(guidewire, wire.data(), wire.size(), cam, image.data());
    benchmark::DoNotOptimize(image.data());
  }
}
BENCHMARK(BM_InstrumentImage512)->Unit(benchmark::kMillisecond);

const Phantom& bench_phantom() {
  static const Phantom ph = [] {
    PhantomOptions po;
    po.size = {8, 8, 8};  // the centreline does not depend on the grid
    po.noise_hu = 0.0;
    return make_phantom(po);
  }();
  return ph;
}

// range(0): steps per second (30: one step per frame, 1000: the simulation's 1 ms step)
void BM_ContrastStepPhantom(benchmark::State& state) {
  const Phantom& ph = bench_phantom();
  ContrastOptions o;
  for (const auto& l : ph.landmarks)
    if (l.name == "aortic_inlet") o.root_mm = l.position_mm;
  const ContrastModel m = make_contrast_model(ph.centreline, o);
  ContrastState st = make_contrast_state(m);
  ContrastInputs in;
  in.injecting = true;
  in.rate_ml_per_s = 5.0;
  in.volume_ml = 1e9;
  for (const auto& l : ph.landmarks)
    if (l.name == "left_renal_target") in.tip_mm = l.position_mm;
  const double dt = 1.0 / static_cast<double>(state.range(0));
  std::vector<double> seg(m.segments.size());
  for (auto _ : state) {
    step_contrast(m, in, st, dt);
    segment_concentrations(m, st, seg.data());
    benchmark::DoNotOptimize(seg.data());
  }
  state.counters["cells"] = static_cast<double>(m.cell_volume_mm3.size());
  state.counters["segments"] = static_cast<double>(m.segments.size());
  state.counters["substeps"] = st.last_substeps;
  // the flows the Murray split gives, ml/s
  for (const auto& b : m.branches) {
    if (b.name == "left_renal") state.counters["left_renal_ml_per_s"] = b.flow_ml_per_s;
    if (b.name == "left_common_iliac") state.counters["left_iliac_ml_per_s"] = b.flow_ml_per_s;
    if (b.name == "sma") state.counters["sma_ml_per_s"] = b.flow_ml_per_s;
  }
}
BENCHMARK(BM_ContrastStepPhantom)->Arg(30)->Arg(1000)->ArgName("steps_per_s")->Unit(benchmark::kMicrosecond);

}  // namespace
