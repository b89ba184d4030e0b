// The per-tick haptic safety chain; see safety.h for the order of the stages and haptics/SAFETY.md
// for the bounds each one guarantees.
#include "vasculab/haptics/safety.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

#include "vasculab/common/error.h"

namespace vasculab {

namespace {

// ---- validation (not real-time: may allocate and throw) ----

std::string field(const char* name, int index = -1) {
  std::string s = std::string("SafetyLimits.") + name;
  if (index >= 0) s += "[" + std::to_string(index) + "]";
  return s;
}

template <class T>
[[noreturn]] void reject(const std::string& subject, T value, const char* accepted) {
  std::ostringstream detail;
  detail << "got " << value << "; accepted: " << accepted;
  throw InputError(subject, detail.str());
}

void require_positive(const std::string& subject, double v) {
  if (!(std::isfinite(v) && v > 0.0)) reject(subject, v, "a finite number > 0");
}
void require_non_negative(const std::string& subject, double v) {
  if (!(std::isfinite(v) && v >= 0.0)) reject(subject, v, "a finite number >= 0");
}

// ---- the real-time part: no allocation, no throw ----

bool finite(double v) { return std::isfinite(v); }

// a model is usable when its channel count is in range and every used field is finite, with
// non-negative stiffness and damping
bool model_valid(const LocalForceModel& m) {
  if (m.channels < 0 || m.channels > kMaxChannels) return false;
  for (int c = 0; c < m.channels; ++c) {
    const LocalForceChannel& ch = m.channel[c];
    if (!(finite(ch.depth_mm) && finite(ch.roll_rad) && finite(ch.force_N) && finite(ch.torque_Nmm)))
      return false;
    if (!(finite(ch.stiffness_N_per_mm) && ch.stiffness_N_per_mm >= 0.0)) return false;
    if (!(finite(ch.torsional_stiffness_Nmm_per_rad) && ch.torsional_stiffness_Nmm_per_rad >= 0.0)) return false;
    if (!(finite(ch.damping_Ns_per_mm) && ch.damping_Ns_per_mm >= 0.0)) return false;
    if (!(finite(ch.torsional_damping_Nmms_per_rad) && ch.torsional_damping_Nmms_per_rad >= 0.0)) return false;
  }
  return true;
}

bool sample_finite(const DeviceSample& s) {
  for (const DeviceChannelSample& ch : s.channel) {
    if (!ch.present) continue;
    if (!(finite(ch.depth_mm) && finite(ch.roll_rad) && finite(ch.depth_velocity_mm_per_s) &&
          finite(ch.roll_velocity_rad_per_s)))
      return false;
  }
  return true;
}

void reset_channel(SafetyChannelState& cs) { cs = SafetyChannelState{}; }

// the value moved towards `target` by at most `step` from `last`
double slew(double last, double target, double step, bool* limited) {
  const double d = target - last;
  if (d > step) {
    *limited = true;
    return last + step;
  }
  if (d < -step) {
    *limited = true;
    return last - step;
  }
  return target;
}

double clamp_abs(double v, double max_abs, bool* clamped) {
  if (v > max_abs) {
    *clamped = true;
    return max_abs;
  }
  if (v < -max_abs) {
    *clamped = true;
    return -max_abs;
  }
  return v;
}

// scales `force_N` down to norm max_norm_N; true when it did
bool limit_norm(std::array<double, kMaxChannels>& force_N, double max_norm_N) {
  double norm2 = 0.0;
  for (double f : force_N) norm2 += f * f;
  if (!(norm2 > max_norm_N * max_norm_N)) return false;
  const double scale = max_norm_N / std::sqrt(norm2);
  for (double& f : force_N) f *= scale;
  return true;
}

// passivity controller for one axis: when the observed energy is negative, the damping that
// dissipates it over the next interval, alpha = -E / (T v^2), capped; returns the force to add
double passivity_force(double energy, double velocity, double dt_s, double min_speed, double max_damping) {
  if (!(energy < 0.0) || std::fabs(velocity) < min_speed || !(dt_s > 0.0)) return 0.0;
  const double alpha = std::min(-energy / (dt_s * velocity * velocity), max_damping);
  return -alpha * velocity;
}

}  // namespace

void validate_safety_limits(const SafetyLimits& l) {
  for (int c = 0; c < kMaxChannels; ++c) {
    require_positive(field("max_force_N", c), l.max_force_N[c]);
    require_positive(field("max_torque_Nmm", c), l.max_torque_Nmm[c]);
  }
  require_positive(field("max_force_norm_N"), l.max_force_norm_N);
  require_positive(field("max_force_rate_N_per_s"), l.max_force_rate_N_per_s);
  require_positive(field("max_torque_rate_Nmm_per_s"), l.max_torque_rate_Nmm_per_s);
  if (l.stale_after_us <= 0) reject(field("stale_after_us"), l.stale_after_us, "an integer > 0 (microseconds)");
  if (l.stale_ramp_us <= 0) reject(field("stale_ramp_us"), l.stale_ramp_us, "an integer > 0 (microseconds)");
  require_positive(field("engage_force_N"), l.engage_force_N);
  require_positive(field("engage_torque_Nmm"), l.engage_torque_Nmm);
  if (l.engage_ramp_us < 0) reject(field("engage_ramp_us"), l.engage_ramp_us, "an integer >= 0 (microseconds)");
  if (l.nominal_tick_us <= 0) reject(field("nominal_tick_us"), l.nominal_tick_us, "an integer > 0 (microseconds)");
  require_non_negative(field("device_damping_Ns_per_mm"), l.device_damping_Ns_per_mm);
  require_non_negative(field("device_torsional_damping_Nmms_per_rad"), l.device_torsional_damping_Nmms_per_rad);
  require_positive(field("passivity_max_damping_Ns_per_mm"), l.passivity_max_damping_Ns_per_mm);
  require_positive(field("passivity_max_torsional_damping_Nmms_per_rad"),
                   l.passivity_max_torsional_damping_Nmms_per_rad);
  require_positive(field("passivity_min_speed_mm_per_s"), l.passivity_min_speed_mm_per_s);
  require_positive(field("passivity_min_speed_rad_per_s"), l.passivity_min_speed_rad_per_s);
  require_positive(field("passivity_energy_cap_Nmm"), l.passivity_energy_cap_Nmm);
}

SafetyOutput safety_tick(const SafetyLimits& limits, SafetyState& state, int64_t now_us,
                         const LocalForceModel* latest, const DeviceSample& sample) noexcept {
  SafetyOutput out;

  // tick interval (the nominal one on the first tick); a clock going backwards is a fault
  double dt_s = static_cast<double>(limits.nominal_tick_us) * 1e-6;
  bool clock_fault = false;
  if (state.has_last_tick) {
    if (now_us < state.last_tick_us)
      clock_fault = true;
    else
      dt_s = static_cast<double>(now_us - state.last_tick_us) * 1e-6;
  }
  state.has_last_tick = true;
  state.last_tick_us = now_us;

  // 1. faults: zero force on this very tick, every channel disengaged
  const bool nan_fault = !sample_finite(sample) || (latest != nullptr && !model_valid(*latest));
  const bool device_fault = !sample.device_ok;
  if (nan_fault) ++state.nan_count;
  if (clock_fault) ++state.clock_fault_count;
  if (device_fault) ++state.device_fault_count;
  if (nan_fault || clock_fault || device_fault || !sample.homed) {
    for (SafetyChannelState& cs : state.channel) reset_channel(cs);
    out.fault = nan_fault || clock_fault || device_fault;
    return out;
  }

  // 2. staleness: no model, or one older than stale_after_us; the ramp-down starts at the instant
  // the model became stale, so the output is zero from published_us + stale_after_us + stale_ramp_us
  bool stale = latest == nullptr;
  int64_t stale_since_us = now_us;
  if (latest != nullptr && latest->published_us < now_us - limits.stale_after_us) {  // age > limit
    stale = true;
    stale_since_us = latest->published_us + limits.stale_after_us;
  }
  if (stale) {
    ++state.stale_count;
    out.stale = true;
  }

  // 3-5. per channel: virtual coupling, engage gate and ramp, clamp
  std::array<bool, kMaxChannels> normal{};  // channels on the normal path (engaged, fresh)
  std::array<double, kMaxChannels> force_N{};
  std::array<double, kMaxChannels> torque_Nmm{};
  bool clamped = false;
  for (int c = 0; c < kMaxChannels; ++c) {
    SafetyChannelState& cs = state.channel[c];
    const DeviceChannelSample& s = sample.channel[c];
    const bool modelled = latest != nullptr && c < latest->channels;
    if (!s.present || (!stale && !modelled)) {
      reset_channel(cs);
      continue;
    }

    // passivity observer: the energy the virtual environment absorbed over the interval that just
    // ended, with the last output held (zero-order hold), plus the device damping's dissipation,
    // which is at least b dx^2 / T over an interval of length T (Cauchy-Schwarz)
    if (cs.observer_valid) {
      const double dx_mm = s.depth_mm - cs.last_depth_mm;
      const double dr_rad = s.roll_rad - cs.last_roll_rad;
      cs.energy_Nmm -= cs.last_force_N * dx_mm;
      cs.torsional_energy_Nmm -= cs.last_torque_Nmm * dr_rad;
      if (dt_s > 0.0) {
        cs.energy_Nmm += limits.device_damping_Ns_per_mm * dx_mm * dx_mm / dt_s;
        cs.torsional_energy_Nmm += limits.device_torsional_damping_Nmms_per_rad * dr_rad * dr_rad / dt_s;
      }
      cs.energy_Nmm = std::min(cs.energy_Nmm, limits.passivity_energy_cap_Nmm);
      cs.torsional_energy_Nmm = std::min(cs.torsional_energy_Nmm, limits.passivity_energy_cap_Nmm);
    }
    cs.observer_valid = true;
    cs.last_depth_mm = s.depth_mm;
    cs.last_roll_rad = s.roll_rad;

    // an engaged channel whose model goes stale starts ramping its last output down to zero
    if (stale && cs.engaged) {
      cs.engaged = false;
      cs.ramping_down = true;
      cs.ramp_down_start_us = stale_since_us;
      cs.held_force_N = cs.last_force_N;
      cs.held_torque_Nmm = cs.last_torque_Nmm;
    }
    // the ramp-down runs to its end even when a fresh model arrives meanwhile; it bypasses the
    // slew limit (moving towards zero is always allowed)
    if (cs.ramping_down) {
      const double elapsed = static_cast<double>(now_us - cs.ramp_down_start_us);
      const double factor = std::clamp(1.0 - elapsed / static_cast<double>(limits.stale_ramp_us), 0.0, 1.0);
      if (factor <= 0.0) cs.ramping_down = false;
      force_N[c] = cs.held_force_N * factor;
      torque_Nmm[c] = cs.held_torque_Nmm * factor;
      continue;
    }
    if (stale) continue;

    // virtual coupling: the local model at the current sample
    const LocalForceChannel& m = latest->channel[c];
    double f = m.force_N - m.stiffness_N_per_mm * (s.depth_mm - m.depth_mm) -
               m.damping_Ns_per_mm * s.depth_velocity_mm_per_s;
    double t = m.torque_Nmm - m.torsional_stiffness_Nmm_per_rad * (s.roll_rad - m.roll_rad) -
               m.torsional_damping_Nmms_per_rad * s.roll_velocity_rad_per_s;

    // engage gate: only when the commanded force and torque are small, then a linear ramp
    if (!cs.engaged) {
      if (std::fabs(f) < limits.engage_force_N && std::fabs(t) < limits.engage_torque_Nmm) {
        cs.engaged = true;
        cs.engage_start_us = now_us;
      } else {
        continue;
      }
    }
    if (limits.engage_ramp_us > 0) {
      const double ramp = std::min(1.0, static_cast<double>(now_us - cs.engage_start_us) /
                                            static_cast<double>(limits.engage_ramp_us));
      f *= ramp;
      t *= ramp;
    }

    // clamp per channel
    force_N[c] = clamp_abs(f, limits.max_force_N[c], &clamped);
    torque_Nmm[c] = clamp_abs(t, limits.max_torque_Nmm[c], &clamped);
    normal[c] = true;
  }

  // scale the force vector down to the norm limit (absent channels are zero and do not count)
  if (limit_norm(force_N, limits.max_force_norm_N)) out.norm_limited = true;

  // 6-7. slew-rate limit, then the passivity controller (which only dissipates and is not slewed)
  bool slewed = false;
  bool passive = false;
  // (after a stall of the loop the step is that of two nominal ticks, not of the whole gap)
  const double slew_dt_s = std::min(dt_s, 2.0 * static_cast<double>(limits.nominal_tick_us) * 1e-6);
  const double force_step_N = limits.max_force_rate_N_per_s * slew_dt_s;
  const double torque_step_Nmm = limits.max_torque_rate_Nmm_per_s * slew_dt_s;
  const double pc_dt_s = dt_s > 0.0 ? dt_s : static_cast<double>(limits.nominal_tick_us) * 1e-6;
  for (int c = 0; c < kMaxChannels; ++c) {
    if (!normal[c]) continue;
    SafetyChannelState& cs = state.channel[c];
    const DeviceChannelSample& s = sample.channel[c];
    force_N[c] = slew(cs.last_force_N, force_N[c], force_step_N, &slewed);
    torque_Nmm[c] = slew(cs.last_torque_Nmm, torque_Nmm[c], torque_step_Nmm, &slewed);
    if (limits.passivity_enabled) {
      const double df = passivity_force(cs.energy_Nmm, s.depth_velocity_mm_per_s, pc_dt_s,
                                        limits.passivity_min_speed_mm_per_s, limits.passivity_max_damping_Ns_per_mm);
      const double dt = passivity_force(cs.torsional_energy_Nmm, s.roll_velocity_rad_per_s, pc_dt_s,
                                        limits.passivity_min_speed_rad_per_s,
                                        limits.passivity_max_torsional_damping_Nmms_per_rad);
      if (df != 0.0 || dt != 0.0) {
        passive = true;
        force_N[c] = clamp_abs(force_N[c] + df, limits.max_force_N[c], &clamped);
        torque_Nmm[c] = clamp_abs(torque_Nmm[c] + dt, limits.max_torque_Nmm[c], &clamped);
      }
    }
  }
  // the envelope once more: the slew limit moves each channel on its own and the controller adds
  // damping, either of which could leave the vector above the norm limit
  if (limit_norm(force_N, limits.max_force_norm_N)) out.norm_limited = true;

  // 8. output; the observer integrates what was actually commanded
  for (int c = 0; c < kMaxChannels; ++c) {
    SafetyChannelState& cs = state.channel[c];
    cs.last_force_N = force_N[c];
    cs.last_torque_Nmm = torque_Nmm[c];
    out.force_N[c] = force_N[c];
    out.torque_Nmm[c] = torque_Nmm[c];
    out.engaged[c] = cs.engaged;
    if (cs.engaged || cs.ramping_down) out.enable = true;
  }
  out.clamped = clamped;
  out.slew_limited = slewed;
  out.passivity = passive;
  if (clamped || out.norm_limited) ++state.clamp_count;
  if (slewed) ++state.slew_limited_count;
  if (passive) ++state.passivity_count;
  return out;
}

}  // namespace vasculab
