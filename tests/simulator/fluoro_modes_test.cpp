// Fluoroscopy modes (fluoro_modes.h): exact pulse counts at each rate, cine runs and the store's
// capacity, last-image-hold, DSA of identical frames, roadmap of a frame with itself and its
// overlay law, the counters and relative dose, no allocation and refusals by name.
#include "vasculab/simulator/fluoro_modes.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "malloc_count.h"
#include "vasculab/common/error.h"
#include "vasculab/simulator/detector.h"

namespace vasculab {
namespace {

FluoroModel small_model(double rate = 7.5, int cine_capacity = 8) {
  FluoroOptions o;
  o.width = 8;
  o.height = 4;
  o.pulse_rate_pps = rate;
  o.cine_capacity_frames = cine_capacity;
  return make_fluoro_model(o);
}

// presses `pedal` from t = 0 to t = seconds (released at exactly t = seconds), stepping 1 ms;
// returns the pulses
int64_t run_pedal(const FluoroModel& m, FluoroState& st, double seconds, bool cine, double t0 = 0.0) {
  FluoroInputs in;
  int64_t pulses = 0;
  const int64_t steps = std::llround(seconds * 1000.0);
  for (int64_t k = 0; k < steps; ++k) {
    (cine ? in.cine_pedal : in.fluoro_pedal) = true;
    pulses += advance_fluoro(m, in, st, t0 + static_cast<double>(k) * 1e-3).pulses;
  }
  in = {};
  pulses += advance_fluoro(m, in, st, t0 + seconds).pulses;
  return pulses;
}

TEST(FluoroModes, PulseCountsOverOneSecondAreExactAtEveryRate) {
  // a run's first pulse fires when the pedal goes down: ceil(rate * T) pulses in [0, T)
  const double rates[] = {3.75, 7.5, 15.0, 30.0};
  const int64_t one_second[] = {4, 8, 15, 30};
  const int64_t four_seconds[] = {15, 30, 60, 120};
  for (int k = 0; k < 4; ++k) {
    const FluoroModel m = small_model(rates[k]);
    FluoroState st = make_fluoro_state(m);
    EXPECT_EQ(run_pedal(m, st, 1.0, false), one_second[k]) << rates[k];
    EXPECT_EQ(st.counters.fluoro_frames, one_second[k]);
    EXPECT_NEAR(st.counters.fluoro_time_s, 1.0, 1e-12);
    FluoroState st4 = make_fluoro_state(m);
    EXPECT_EQ(run_pedal(m, st4, 4.0, false), four_seconds[k]) << rates[k];
    EXPECT_NEAR(st4.counters.fluoro_time_s, 4.0, 1e-9);
    EXPECT_EQ(st4.counters.fluoro_runs, 1);
  }
}

TEST(FluoroModes, CineRunsFillTheStoreUpToItsCapacity) {
  const FluoroModel m = small_model(7.5, 10);
  FluoroState st = make_fluoro_state(m);
  FluoroInputs in;
  in.cine_pedal = true;
  std::vector<float> frame(m.pixels);
  for (int k = 0; k < 2000; ++k) {
    const FluoroTick t = advance_fluoro(m, in, st, k * 1e-3);
    if (t.pulses == 0) continue;
    EXPECT_TRUE(t.cine);
    EXPECT_EQ(t.photons_per_pixel, m.options.cine_photons_per_pixel);
    for (size_t i = 0; i < m.pixels; ++i) frame[i] = 0.25f * static_cast<float>(i) + 0.001f * static_cast<float>(t.frame_index);
    record_fluoro_frame(m, in, frame.data(), st);
  }
  in.cine_pedal = false;
  advance_fluoro(m, in, st, 2.0);
  EXPECT_EQ(st.counters.cine_frames, 30);  // 15 frames/s over 2 s
  EXPECT_EQ(st.counters.cine_runs, 1);
  EXPECT_EQ(st.cine_count, 10);
  EXPECT_EQ(st.counters.cine_frames_dropped, 20);
  EXPECT_EQ(st.counters.fluoro_frames, 0);
  EXPECT_NEAR(st.counters.cine_time_s, 2.0, 1e-12);
  // frame 3 as stored: (L + 1) * 4096 rounded
  std::vector<float> back(m.pixels);
  ASSERT_TRUE(cine_frame(m, st, 3, back.data()));
  for (size_t i = 0; i < m.pixels; ++i) EXPECT_NEAR(back[i], 0.25f * static_cast<float>(i) + 0.003f, 0.5 / 4096.0 + 1e-6);
  EXPECT_FALSE(cine_frame(m, st, 10, back.data()));
}

TEST(FluoroModes, LastImageHoldKeepsTheLastFrameWhenThePedalIsUp) {
  const FluoroModel m = small_model();
  FluoroState st = make_fluoro_state(m);
  FluoroInputs in;
  in.fluoro_pedal = true;
  std::vector<float> frame(m.pixels);
  for (int k = 0; k < 500; ++k) {
    const FluoroTick t = advance_fluoro(m, in, st, k * 1e-3);
    if (!t.pulses) continue;
    for (size_t i = 0; i < m.pixels; ++i) frame[i] = static_cast<float>(t.frame_index) + 0.1f * static_cast<float>(i);
    record_fluoro_frame(m, in, frame.data(), st);
  }
  const std::vector<uint8_t> shown = st.display;
  std::vector<uint8_t> expect(m.pixels);
  window_level(frame.data(), m.pixels, m.options.window, m.options.level, expect.data());
  EXPECT_EQ(shown, expect);
  in.fluoro_pedal = false;
  for (int k = 500; k < 1500; ++k) EXPECT_EQ(advance_fluoro(m, in, st, k * 1e-3).pulses, 0);
  EXPECT_TRUE(st.holding);
  EXPECT_EQ(st.display, expect);
  EXPECT_EQ(st.last, frame);
  EXPECT_NEAR(st.counters.fluoro_time_s, 0.5, 1e-12);
}

TEST(FluoroModes, DsaOfIdenticalFramesIsZero) {
  const FluoroModel m = small_model();
  FluoroState st = make_fluoro_state(m);
  FluoroInputs in;
  in.cine_pedal = true;
  in.mode = FluoroMode::kDsa;
  std::vector<float> frame(m.pixels), contrast(m.pixels);
  for (size_t i = 0; i < m.pixels; ++i) frame[i] = 3.0f + 0.05f * static_cast<float>(i), contrast[i] = frame[i] + (i % 3 == 0 ? 0.3f : 0.0f);
  int n = 0;
  for (int k = 0; k < 400; ++k) {
    if (!advance_fluoro(m, in, st, k * 1e-3).pulses) continue;
    record_fluoro_frame(m, in, (n++ < 3 ? frame : contrast).data(), st);
    if (n <= 3) {
      for (size_t i = 0; i < m.pixels; ++i) ASSERT_EQ(st.shown[i], 0.0f);
    }
  }
  ASSERT_GT(n, 3);
  // zero is mid-grey; contrast is dark
  for (size_t i = 0; i < m.pixels; ++i) {
    EXPECT_NEAR(st.shown[i], contrast[i] - frame[i], 1e-6);
    EXPECT_EQ(st.display[i], i % 3 == 0 ? 51 : 128);  // 255 (0.5 - 0.3)
  }
}

// one model and state on a 1 ms clock: acquire() holds the pedal down until the next pulse and
// records `frame` for it; release() lifts the pedal (ending the run)
struct Runner {
  FluoroModel m;
  FluoroState st;
  FluoroInputs in;
  double t = 0.0;
  explicit Runner(const FluoroOptions& o) : m(make_fluoro_model(o)), st(make_fluoro_state(m)) {}
  void acquire(const std::vector<float>& frame) {
    in.fluoro_pedal = true;
    while (!advance_fluoro(m, in, st, t).pulses) t += 1e-3;
    record_fluoro_frame(m, in, frame.data(), st);
    t += 1e-3;
  }
  void release() {
    in.fluoro_pedal = false;
    advance_fluoro(m, in, st, t);
    t += 1e-3;
  }
};

struct RoadmapFrames {
  std::vector<float> mask, filled, device;  // background; + contrast at i % 4 == 1; + a device at 5
  explicit RoadmapFrames(size_t n) : mask(n), filled(n), device(n) {
    for (size_t i = 0; i < n; ++i) {
      mask[i] = 4.0f + 0.01f * static_cast<float>(i);
      filled[i] = mask[i] + (i % 4 == 1 ? 0.6f : 0.0f);
      device[i] = mask[i] + (i == 5 ? 0.3f : 0.0f);
    }
  }
};

TEST(FluoroModes, RoadmapOfAFrameWithItselfIsFlatAndShowsTheVesselsWhenTheContrastIsGone) {
  FluoroOptions o;
  o.width = 8, o.height = 4;
  Runner r(o);
  r.in.mode = FluoroMode::kRoadmap;
  const RoadmapFrames f(r.m.pixels);
  // the building run: the mask, then the opacified frame
  r.acquire(f.mask);
  EXPECT_EQ(r.st.roadmap_phase, RoadmapPhase::kBuilding);
  r.acquire(f.filled);
  r.release();
  EXPECT_EQ(r.st.roadmap_phase, RoadmapPhase::kReady);
  // live: the opacified frame against itself is flat (mid-grey)
  r.acquire(f.filled);
  for (size_t i = 0; i < r.m.pixels; ++i) {
    EXPECT_NEAR(r.st.shown[i], 0.0f, 1e-6);
    EXPECT_EQ(r.st.display[i], 128);
  }
  // live without contrast, a device at pixel 5: vessels white, the device dark
  r.acquire(f.device);
  for (size_t i = 0; i < r.m.pixels; ++i)
    EXPECT_NEAR(r.st.shown[i], (i == 5 ? 0.3f : 0.0f) - (i % 4 == 1 ? 0.6f : 0.0f), 1e-6) << i;
  EXPECT_GT(r.st.display[1], 128);
  EXPECT_LT(r.st.display[4], r.st.display[1]);
  EXPECT_LT(r.st.display[5], r.st.display[1]);
  // reset: the next run builds a new map
  r.release();
  r.in.reset_roadmap = true;
  r.release();
  EXPECT_EQ(r.st.roadmap_phase, RoadmapPhase::kEmpty);
}

TEST(FluoroModes, RoadmapOverlayLightensTheLiveImageByGainTimesThePeak) {
  FluoroOptions o;
  o.width = 8, o.height = 4;
  o.roadmap_law = RoadmapLaw::kOverlay;
  o.roadmap_gain = 0.5;
  Runner r(o);
  r.in.mode = FluoroMode::kRoadmap;
  const RoadmapFrames f(r.m.pixels);
  r.acquire(f.mask);
  r.acquire(f.filled);
  r.acquire(f.mask);  // the peak is per pixel: a later clear frame does not lower it
  r.release();
  r.acquire(f.device);
  std::vector<uint8_t> expect(r.m.pixels);
  for (size_t i = 0; i < r.m.pixels; ++i)
    EXPECT_NEAR(r.st.shown[i], f.device[i] - 0.5f * (f.filled[i] - f.mask[i]), 1e-6) << i;
  window_level(r.st.shown.data(), r.m.pixels, o.window, o.level, expect.data());
  EXPECT_EQ(r.st.display, expect);
}

TEST(FluoroModes, DoseCountsFramesTimesRelativeQuantaTimesExposedArea) {
  FluoroOptions o;
  o.width = 4, o.height = 4;
  o.pulse_rate_pps = 15.0;
  o.cine_rate_fps = 7.5;
  o.fluoro_photons_per_pixel = 20000.0;
  o.cine_photons_per_pixel = 200000.0;
  o.reference_photons_per_pixel = 40000.0;
  const FluoroModel m = make_fluoro_model(o);
  FluoroState st = make_fluoro_state(m);
  FluoroInputs in;
  in.exposed_fraction = 0.5;
  in.fluoro_pedal = true;
  for (int k = 0; k < 1000; ++k) advance_fluoro(m, in, st, k * 1e-3);  // 15 pulses
  in.fluoro_pedal = false;
  in.cine_pedal = true;
  in.exposed_fraction = 1.0;
  for (int k = 1000; k < 2000; ++k) advance_fluoro(m, in, st, k * 1e-3);  // 8 frames
  in.cine_pedal = false;
  advance_fluoro(m, in, st, 2.0);
  EXPECT_EQ(st.counters.fluoro_frames, 15);
  EXPECT_EQ(st.counters.cine_frames, 8);
  EXPECT_NEAR(st.counters.fluoro_time_s, 1.0, 1e-12);
  EXPECT_NEAR(st.counters.cine_time_s, 1.0, 1e-12);
  EXPECT_NEAR(st.counters.dose_units, 15 * 0.5 * 0.5 + 8 * 5.0 * 1.0, 1e-12);
  EXPECT_EQ(st.pulses_total, 23u);
  // time going back and a bad exposed fraction are faults
  EXPECT_EQ(advance_fluoro(m, in, st, 1.0).pulses, 0);
  EXPECT_EQ(st.faults, 1);
  in.fluoro_pedal = true;
  in.exposed_fraction = 2.0;
  EXPECT_EQ(advance_fluoro(m, in, st, 3.0).pulses, 1);
  EXPECT_EQ(st.faults, 2);
}

TEST(FluoroModes, AdvanceAndRecordAllocateNothing) {
  if (!test::malloc_counting_available()) GTEST_SKIP() << "allocations are not counted under a sanitizer";
  const FluoroModel m = small_model(30.0, 4);
  FluoroState st = make_fluoro_state(m);
  std::vector<float> frame(m.pixels, 2.0f);
  FluoroInputs in;
  test::start_counting_mallocs();
  for (int k = 0; k < 3000; ++k) {
    in.fluoro_pedal = k < 1000;
    in.cine_pedal = k >= 1500 && k < 2500;
    in.mode = k < 2000 ? FluoroMode::kRoadmap : FluoroMode::kDsa;
    if (advance_fluoro(m, in, st, k * 1e-3).pulses) record_fluoro_frame(m, in, frame.data(), st);
  }
  EXPECT_EQ(test::stop_counting_mallocs(), 0);
  EXPECT_GT(st.counters.cine_frames_dropped, 0);
}

TEST(FluoroModes, BadOptionsAreRefusedByName) {
  auto refuses = [](const FluoroOptions& o, const std::string& name) {
    try {
      make_fluoro_model(o);
      ADD_FAILURE() << "accepted " << name;
    } catch (const InputError& e) {
      EXPECT_EQ(e.subject(), name);
      EXPECT_NE(std::string(e.what()).find("accepted"), std::string::npos) << e.what();
    }
  };
  FluoroOptions o;
  o.pulse_rate_pps = 10.0;
  refuses(o, "--pulse-rate");
  o = {};
  o.cine_rate_fps = 0.0;
  refuses(o, "--cine-rate");
  o = {};
  o.width = 0;
  refuses(o, "--width");
  o = {};
  o.fluoro_photons_per_pixel = -1.0;
  refuses(o, "--fluoro-photons");
  o = {};
  o.cine_photons_per_pixel = std::nan("");
  refuses(o, "--cine-photons");
  o = {};
  o.reference_photons_per_pixel = 0.0;
  refuses(o, "--reference-photons");
  o = {};
  o.cine_capacity_frames = -1;
  refuses(o, "--cine-capacity");
  o = {};
  o.subtraction_window = 0.0;
  refuses(o, "--subtraction-window");
  o = {};
  o.roadmap_gain = -1.0;
  refuses(o, "--roadmap-gain");
}

}  // namespace
}  // namespace vasculab
