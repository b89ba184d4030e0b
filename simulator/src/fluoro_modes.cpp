// Fluoroscopy modes and counters (fluoro_modes.h): the pulse schedule, runs, last-image-hold, the
// cine store, DSA and roadmap on log-domain frames.
#include "vasculab/simulator/fluoro_modes.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"
#include "vasculab/simulator/detector.h"

namespace vasculab {

namespace {

constexpr double kPulseSlack_s = 1e-9;   // a pulse due within a nanosecond of now fires now
constexpr float kCineScale = 4096.0f;    // cine store steps per unit of L
constexpr float kCineOffset = 1.0f;      // stored value = (L + 1) * 4096: L in [-1, 15)

void positive(const char* name, double v, const char* what) {
  if (!std::isfinite(v) || v <= 0.0) throw InputError(name, format_number(v) + " is out of range; accepted: " + what);
}

}  // namespace

FluoroModel make_fluoro_model(const FluoroOptions& o) {
  if (o.width < 1 || o.width > 16384)
    throw InputError("--width", std::to_string(o.width) + " pixels is out of range; accepted: 1..16384");
  if (o.height < 1 || o.height > 16384)
    throw InputError("--height", std::to_string(o.height) + " pixels is out of range; accepted: 1..16384");
  if (o.pulse_rate_pps != 3.75 && o.pulse_rate_pps != 7.5 && o.pulse_rate_pps != 15.0 && o.pulse_rate_pps != 30.0)
    throw InputError("--pulse-rate", format_number(o.pulse_rate_pps) + " pulses/s is not offered; accepted: 3.75, 7.5, 15, 30");
  if (!std::isfinite(o.cine_rate_fps) || o.cine_rate_fps <= 0.0 || o.cine_rate_fps > 60.0)
    throw InputError("--cine-rate", format_number(o.cine_rate_fps) + " frames/s is out of range; accepted: 0 < rate <= 60");
  positive("--fluoro-photons", o.fluoro_photons_per_pixel, "a finite count > 0 per pixel");
  positive("--cine-photons", o.cine_photons_per_pixel, "a finite count > 0 per pixel");
  positive("--reference-photons", o.reference_photons_per_pixel, "a finite count > 0 per pixel");
  if (o.cine_capacity_frames < 0 || o.cine_capacity_frames > 100000)
    throw InputError("--cine-capacity", std::to_string(o.cine_capacity_frames) + " frames is out of range; accepted: 0..100000");
  positive("--window", o.window, "a finite width > 0");
  if (!std::isfinite(o.level)) throw InputError("--level", "must be finite");
  positive("--subtraction-window", o.subtraction_window, "a finite width > 0");
  if (!std::isfinite(o.roadmap_gain) || o.roadmap_gain < 0.0)
    throw InputError("--roadmap-gain", format_number(o.roadmap_gain) + " is out of range; accepted: a finite value >= 0");
  FluoroModel m;
  m.options = o;
  m.pixels = static_cast<size_t>(o.width) * static_cast<size_t>(o.height);
  return m;
}

FluoroState make_fluoro_state(const FluoroModel& m) {
  FluoroState s;
  s.last.assign(m.pixels, 0.0f);
  s.dsa_mask.assign(m.pixels, 0.0f);
  s.roadmap_mask.assign(m.pixels, 0.0f);
  s.roadmap_peak.assign(m.pixels, 0.0f);
  s.shown.assign(m.pixels, 0.0f);
  s.display.assign(m.pixels, 0);
  s.cine.assign(m.pixels * static_cast<size_t>(m.options.cine_capacity_frames), 0);
  return s;
}

FluoroTick advance_fluoro(const FluoroModel& m, const FluoroInputs& in, FluoroState& st, double t_now_s) {
  FluoroTick tick;
  if (!std::isfinite(t_now_s) || (st.started && t_now_s < st.time_s)) {
    ++st.faults;
    return tick;
  }
  // the interval since the last call belongs to the run that was on then
  const double dt = st.started ? t_now_s - st.time_s : 0.0;
  if (st.run == RunKind::kFluoro) st.counters.fluoro_time_s += dt;
  if (st.run == RunKind::kCine) st.counters.cine_time_s += dt;
  st.time_s = t_now_s;
  st.started = true;
  if (in.reset_roadmap) st.roadmap_phase = RoadmapPhase::kEmpty;

  const RunKind want = in.cine_pedal ? RunKind::kCine : in.fluoro_pedal ? RunKind::kFluoro : RunKind::kNone;
  if (want != st.run) {
    // a roadmap's first run ends: the map is ready
    if (st.roadmap_phase == RoadmapPhase::kBuilding) st.roadmap_phase = RoadmapPhase::kReady;
    st.run = want;
    st.run_start_s = t_now_s;
    st.run_next_pulse = 0;
    st.has_dsa_mask = false;  // each run takes its own DSA mask
    if (want == RunKind::kFluoro) ++st.counters.fluoro_runs;
    if (want == RunKind::kCine) ++st.counters.cine_runs;
  }
  st.holding = st.run == RunKind::kNone && st.has_frame;
  if (st.run == RunKind::kNone) return tick;

  // pulses due at run_start + k / rate
  const bool cine = st.run == RunKind::kCine;
  const double rate = cine ? m.options.cine_rate_fps : m.options.pulse_rate_pps;
  while (t_now_s + kPulseSlack_s >= st.run_start_s + static_cast<double>(st.run_next_pulse) / rate) {
    ++st.run_next_pulse;
    ++tick.pulses;
  }
  if (tick.pulses == 0) return tick;
  double exposed = in.exposed_fraction;
  if (!std::isfinite(exposed) || exposed <= 0.0 || exposed > 1.0) {
    ++st.faults;
    exposed = 1.0;
  }
  tick.cine = cine;
  tick.photons_per_pixel = cine ? m.options.cine_photons_per_pixel : m.options.fluoro_photons_per_pixel;
  st.pulses_total += static_cast<uint64_t>(tick.pulses);
  tick.frame_index = st.pulses_total - 1;
  (cine ? st.counters.cine_frames : st.counters.fluoro_frames) += tick.pulses;
  st.counters.dose_units += tick.pulses * tick.photons_per_pixel / m.options.reference_photons_per_pixel * exposed;
  return tick;
}

void record_fluoro_frame(const FluoroModel& m, const FluoroInputs& in, const float* measured, FluoroState& st) {
  if (!measured) {
    ++st.faults;
    return;
  }
  const size_t n = m.pixels;
  std::copy(measured, measured + n, st.last.begin());
  st.has_frame = true;
  // the cine store
  if (st.run == RunKind::kCine) {
    if (st.cine_count < m.options.cine_capacity_frames) {
      uint16_t* out = st.cine.data() + static_cast<size_t>(st.cine_count) * n;
      for (size_t i = 0; i < n; ++i)
        out[i] = static_cast<uint16_t>(std::clamp((measured[i] + kCineOffset) * kCineScale + 0.5f, 0.0f, 65535.0f));
      ++st.cine_count;
    } else {
      ++st.counters.cine_frames_dropped;
    }
  }
  // the mode
  double window = m.options.window, level = m.options.level;
  const double sub_window = m.options.subtraction_window;
  float* shown = st.shown.data();
  switch (in.mode) {
    case FluoroMode::kLive:
      std::copy(measured, measured + n, shown);
      break;
    case FluoroMode::kDsa:
      if (!st.has_dsa_mask) {
        std::copy(measured, measured + n, st.dsa_mask.begin());
        st.has_dsa_mask = true;
      }
      for (size_t i = 0; i < n; ++i) shown[i] = measured[i] - st.dsa_mask[i];
      window = sub_window, level = 0.0;
      break;
    case FluoroMode::kRoadmap:
      if (st.roadmap_phase == RoadmapPhase::kEmpty) {
        // the run's first frame is the mask
        std::copy(measured, measured + n, st.roadmap_mask.begin());
        std::fill(st.roadmap_peak.begin(), st.roadmap_peak.end(), 0.0f);
        st.roadmap_phase = RoadmapPhase::kBuilding;
      }
      if (st.roadmap_phase == RoadmapPhase::kBuilding) {
        // per-pixel peak opacification over the mask
        for (size_t i = 0; i < n; ++i) {
          const float d = measured[i] - st.roadmap_mask[i];
          st.roadmap_peak[i] = std::max(st.roadmap_peak[i], d);
          shown[i] = d;
        }
        window = sub_window, level = 0.0;
      } else if (m.options.roadmap_law == RoadmapLaw::kSubtracted) {
        for (size_t i = 0; i < n; ++i) shown[i] = measured[i] - st.roadmap_mask[i] - st.roadmap_peak[i];
        window = sub_window, level = 0.0;
      } else {
        const float g = static_cast<float>(m.options.roadmap_gain);
        for (size_t i = 0; i < n; ++i) shown[i] = measured[i] - g * st.roadmap_peak[i];
      }
      break;
  }
  window_level(shown, n, window, level, st.display.data());
}

bool cine_frame(const FluoroModel& m, const FluoroState& st, int32_t k, float* out) {
  if (k < 0 || k >= st.cine_count || !out) return false;
  const uint16_t* in = st.cine.data() + static_cast<size_t>(k) * m.pixels;
  for (size_t i = 0; i < m.pixels; ++i) out[i] = static_cast<float>(in[i]) / kCineScale - kCineOffset;
  return true;
}

}  // namespace vasculab
