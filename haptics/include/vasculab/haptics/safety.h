#pragma once
// The per-tick haptic safety chain (issue 9, layer 4): the 1 kHz loop calls safety_tick() once per
// tick with the latest local force model published by the simulation and the device's sample, and
// sends the returned per-channel force/torque commands to the device.
//
// The chain, in order: fault check (NaN/Inf in the model or the sample, clock going backwards,
// device not ok) -> staleness -> virtual coupling (the local model evaluated at the sample) ->
// engage gate and ramp -> clamp per channel, then scale to the norm limit -> slew-rate limit ->
// passivity observer/controller -> the clamp and norm limit once more -> output. See
// haptics/SAFETY.md for the design, the sign conventions and the bounds each stage guarantees.
//
// Units: mm, rad, N, N·mm, s (rates per s), microseconds for time stamps. Energies are in N·mm (mJ).
// Sign convention: force_N > 0 pushes the instrument towards larger depth_mm (the device's force
// on the user's hand along the insertion axis); torque_Nmm > 0 turns it towards larger roll_rad.
#include <array>
#include <cstdint>

namespace vasculab {

inline constexpr int kMaxChannels = 3;

/// One channel of a local force model: the force and torque the simulation computed at
/// (depth_mm, roll_rad), and how they change around it. At depth d, roll r and velocities v, w the
/// model gives force_N - stiffness_N_per_mm (d - depth_mm) - damping_Ns_per_mm v and
/// torque_Nmm - torsional_stiffness_Nmm_per_rad (r - roll_rad) - torsional_damping_Nmms_per_rad w.
struct LocalForceChannel {
  double depth_mm = 0.0;
  double roll_rad = 0.0;
  double force_N = 0.0;
  double torque_Nmm = 0.0;
  double stiffness_N_per_mm = 0.0;               // >= 0
  double torsional_stiffness_Nmm_per_rad = 0.0;  // >= 0
  double damping_Ns_per_mm = 0.0;                // >= 0, optional
  double torsional_damping_Nmms_per_rad = 0.0;   // >= 0, optional
};

/// A local force model as the simulation publishes it, at its own rate. `channels` (0..3) channels
/// are valid; published_us is the time (same clock as safety_tick's now_us) of the configuration.
struct LocalForceModel {
  int64_t published_us = 0;
  int channels = 0;
  std::array<LocalForceChannel, kMaxChannels> channel{};
};

/// One channel of the device's sample: position and velocity along the insertion and roll axes.
/// A channel that is not present (no instrument loaded) is ignored and outputs zero.
struct DeviceChannelSample {
  bool present = false;
  double depth_mm = 0.0;
  double roll_rad = 0.0;
  double depth_velocity_mm_per_s = 0.0;
  double roll_velocity_rad_per_s = 0.0;
};

/// The device's sample for one tick: per channel state, whether the device is homed (positions are
/// valid) and whether it reports itself healthy.
struct DeviceSample {
  std::array<DeviceChannelSample, kMaxChannels> channel{};
  bool homed = false;
  bool device_ok = true;
};

/// The limits and settings of the safety chain; the defaults are for a catheter trainer at 1 kHz.
/// Check with validate_safety_limits() before the loop starts.
struct SafetyLimits {
  // clamp: per channel |force| and |torque|, then the norm of the force vector over the channels
  std::array<double, kMaxChannels> max_force_N{4.0, 4.0, 4.0};
  std::array<double, kMaxChannels> max_torque_Nmm{10.0, 10.0, 10.0};
  double max_force_norm_N = 6.0;
  // slew-rate limit: the most the output may change per second (per tick: rate x tick interval,
  // the interval counted at most as 2 x nominal_tick_us so that a stalled loop does not jump)
  double max_force_rate_N_per_s = 200.0;
  double max_torque_rate_Nmm_per_s = 1000.0;
  // staleness: a model older than stale_after_us ramps the output to zero over stale_ramp_us
  int64_t stale_after_us = 50000;
  int64_t stale_ramp_us = 5000;
  // engage gate: a channel engages only when homed and its commanded |force| < engage_force_N and
  // |torque| < engage_torque_Nmm, then ramps up linearly over engage_ramp_us (0: at once)
  double engage_force_N = 0.05;
  double engage_torque_Nmm = 0.5;
  int64_t engage_ramp_us = 200000;
  // the tick interval assumed on the first tick
  int64_t nominal_tick_us = 1000;
  // passivity observer/controller (Hannaford & Ryu 2002), per channel and axis
  bool passivity_enabled = true;
  // the device's own physical damping, credited to the observer as dissipation (0: none, the
  // conservative choice; a measured value makes the observer quiet wherever b > K T / 2 + |B|)
  double device_damping_Ns_per_mm = 0.0;
  double device_torsional_damping_Nmms_per_rad = 0.0;
  // the most damping the controller adds, and the speeds below which it does not act
  double passivity_max_damping_Ns_per_mm = 0.05;
  double passivity_max_torsional_damping_Nmms_per_rad = 5.0;
  double passivity_min_speed_mm_per_s = 0.5;
  double passivity_min_speed_rad_per_s = 0.01;
  // the observed energy is capped so that energy stored long ago cannot pay for later generation
  double passivity_energy_cap_Nmm = 1000.0;
};

/// Throws vasculab::InputError when a field of `limits` is out of range; the subject names the
/// field (e.g. "SafetyLimits.max_force_N[1]") and the detail says the value and what is accepted.
void validate_safety_limits(const SafetyLimits& limits);

/// The mutable state of one channel of the chain (see SafetyState).
struct SafetyChannelState {
  bool engaged = false;
  int64_t engage_start_us = 0;
  // stale ramp-down: output = held x (1 - (now - start) / stale_ramp_us) while active
  bool ramping_down = false;
  int64_t ramp_down_start_us = 0;
  double held_force_N = 0.0;
  double held_torque_Nmm = 0.0;
  // the last output (the force held over the interval that follows it)
  double last_force_N = 0.0;
  double last_torque_Nmm = 0.0;
  // passivity observer: the energy the virtual environment has absorbed so far, in N·mm, with the
  // last output held over each interval: E += -f_held (x_n - x_(n-1)) + b_device (x_n - x_(n-1))^2 / T.
  // E < 0 means the environment (the sampled model, the hold) has generated energy.
  bool observer_valid = false;
  double last_depth_mm = 0.0;
  double last_roll_rad = 0.0;
  double energy_Nmm = 0.0;
  double torsional_energy_Nmm = 0.0;
};

/// The mutable state of the chain: one per device, zero-initialised before the first tick.
/// Counters count ticks in which a stage acted (any channel).
struct SafetyState {
  std::array<SafetyChannelState, kMaxChannels> channel{};
  bool has_last_tick = false;
  int64_t last_tick_us = 0;
  int64_t nan_count = 0;           // NaN/Inf in the model or the sample, or an invalid model
                                   // (channels outside 0..3, negative stiffness or damping)
  int64_t clock_fault_count = 0;   // now_us went backwards
  int64_t device_fault_count = 0;  // device_ok false
  int64_t stale_count = 0;         // no model, or a model older than stale_after_us
  int64_t clamp_count = 0;         // per channel clamp or norm limit
  int64_t slew_limited_count = 0;
  int64_t passivity_count = 0;     // the passivity controller added damping
};

/// What safety_tick returns: the commands per channel and which stages acted on this tick.
struct SafetyOutput {
  std::array<double, kMaxChannels> force_N{};
  std::array<double, kMaxChannels> torque_Nmm{};
  bool enable = false;  // some channel is engaged or ramping down; false means all commands are 0
  bool fault = false;   // NaN/Inf, clock or device fault: all commands are 0 on this tick
  bool stale = false;
  bool clamped = false;       // a per channel clamp acted
  bool norm_limited = false;  // the force vector was scaled down to max_force_norm_N
  bool slew_limited = false;
  bool passivity = false;     // the passivity controller added damping
  std::array<bool, kMaxChannels> engaged{};
};

/// Runs the safety chain for one tick at time now_us (microseconds, any monotonic clock shared
/// with the model's published_us) and returns per-channel force (N) and torque (N·mm) commands.
/// `latest` is the newest published model (null when none yet); `sample` is the device's state.
/// Never throws and allocates nothing; `limits` must have passed validate_safety_limits().
SafetyOutput safety_tick(const SafetyLimits& limits, SafetyState& state, int64_t now_us,
                         const LocalForceModel* latest, const DeviceSample& sample) noexcept;

}  // namespace vasculab
