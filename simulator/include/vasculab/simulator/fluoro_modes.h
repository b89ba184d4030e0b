#pragma once
// Fluoroscopy modes and dose counters (issue 10): pulsed fluoroscopy on a pedal, last-image-hold,
// cine runs recorded into a preallocated store, DSA (live minus a mask in the log domain) and
// roadmap (a per-pixel peak-opacification vessel map laid over live fluoroscopy), with the
// counters a scenario scores: fluoroscopy time, frames, cine frames and a relative dose. Pure
// bookkeeping on log-domain frames (detector.h's DetectorFrame::measured); the renderer makes the
// frames. A const FluoroModel and a mutable FluoroState: advance_fluoro() and
// record_fluoro_frame() never throw and allocate nothing. Times in s of simulation time. The
// laws are written down in CONTRAST.md.
#include <cstddef>
#include <cstdint>
#include <vector>

namespace vasculab {

enum class FluoroMode {
  kLive,     ///< the acquired frame as it is
  kDsa,      ///< the first frame of each run is the mask; later frames show frame - mask
  kRoadmap,  ///< first run builds the vessel map, later runs show live fluoroscopy on it
};

/// How a ready roadmap is shown with a live frame L (M: the roadmap's mask, S: its per-pixel peak
/// opacification, all log domain).
enum class RoadmapLaw {
  kSubtracted,  ///< L - M - S on the subtraction window: background cancels, vessels white, devices dark
  kOverlay,     ///< L - gain S on the live window: the live image with the vessels lightened
};

struct FluoroOptions {
  int width = 512, height = 512;               ///< pixels of the frames
  double pulse_rate_pps = 7.5;                 ///< fluoroscopy pulses per second: 3.75, 7.5, 15 or 30
  double cine_rate_fps = 15.0;                 ///< cine frames per second, (0, 60]
  double fluoro_photons_per_pixel = 30000.0;   ///< N0 of a fluoroscopy pulse (> 0)
  double cine_photons_per_pixel = 300000.0;    ///< N0 of a cine frame (> 0): ~10x a pulse
  /// The dose unit: one frame at this N0 over the full field (> 0).
  double reference_photons_per_pixel = 30000.0;
  int cine_capacity_frames = 120;              ///< frames the cine store holds (0..100000)
  double window = 4.0, level = 4.0;            ///< live display window/level (detector.h's law)
  double subtraction_window = 1.0;             ///< DSA / subtracted roadmap window, centred on 0 (> 0)
  RoadmapLaw roadmap_law = RoadmapLaw::kSubtracted;
  double roadmap_gain = 1.0;                   ///< kOverlay: how much of S lightens the live image (>= 0)
};

struct FluoroModel {
  FluoroOptions options;
  size_t pixels = 0;
};

/// Throws InputError naming the option ("--width", "--height", "--pulse-rate", "--cine-rate",
/// "--fluoro-photons", "--cine-photons", "--reference-photons", "--cine-capacity", "--window",
/// "--subtraction-window", "--roadmap-gain") for a value out of range.
FluoroModel make_fluoro_model(const FluoroOptions& options);

/// The operator's controls at one moment.
struct FluoroInputs {
  bool fluoro_pedal = false;                   ///< pulsed fluoroscopy while pressed
  bool cine_pedal = false;                     ///< a cine run while pressed (wins over fluoro)
  FluoroMode mode = FluoroMode::kLive;
  double exposed_fraction = 1.0;               ///< collimated share of the field, (0, 1]
  bool reset_roadmap = false;                  ///< forget the roadmap; the next run builds a new one
};

/// What a scenario scores.
struct FluoroCounters {
  double fluoro_time_s = 0.0;                  ///< time with the fluoroscopy pedal down (not cine)
  double cine_time_s = 0.0;
  int64_t fluoro_frames = 0, cine_frames = 0;  ///< pulses delivered
  int64_t fluoro_runs = 0, cine_runs = 0;
  int64_t cine_frames_dropped = 0;             ///< cine frames past the store's capacity
  /// Sum over frames of (N0 / reference N0) * exposed fraction: frames of full-field reference
  /// fluoroscopy that would give the same dose-area product.
  double dose_units = 0.0;
};

enum class RoadmapPhase { kEmpty, kBuilding, kReady };
enum class RunKind { kNone, kFluoro, kCine };

struct FluoroState {
  double time_s = 0.0;
  bool started = false;
  RunKind run = RunKind::kNone;
  double run_start_s = 0.0;
  int64_t run_next_pulse = 0;                  ///< index within the run of the next pulse
  uint64_t pulses_total = 0;                   ///< all pulses so far (the noise's frame index)
  bool has_frame = false;                      ///< a frame has been acquired
  bool holding = false;                        ///< last-image-hold: no beam, the last frame shown
  bool has_dsa_mask = false;
  RoadmapPhase roadmap_phase = RoadmapPhase::kEmpty;
  std::vector<float> last;                     ///< last acquired log frame
  std::vector<float> dsa_mask, roadmap_mask, roadmap_peak;
  std::vector<float> shown;                    ///< the log-domain image on screen
  std::vector<uint8_t> display;                ///< and its 8-bit display
  std::vector<uint16_t> cine;                  ///< capacity frames, (L + 1) * 4096 rounded
  int32_t cine_count = 0;
  FluoroCounters counters;
  int64_t faults = 0;                          ///< refused inputs (time going back, bad exposed fraction, null frame)
};

FluoroState make_fluoro_state(const FluoroModel& model);

/// What advance_fluoro() asks of the renderer: when pulses > 0, render one frame at
/// photons_per_pixel with noise frame index frame_index and hand it to record_fluoro_frame().
/// pulses > 1 only when the caller's clock skips pulses (all are counted as dose).
struct FluoroTick {
  int pulses = 0;
  bool cine = false;
  double photons_per_pixel = 0.0;
  uint64_t frame_index = 0;
};

/// Advances the pulse schedule and the counters to t_now_s. A run starts when its pedal goes down
/// (its first pulse at once) and pulses at run_start + k / rate; the time counters grow by the
/// interval since the previous call when the pedal was down at that call. Ending a roadmap's first
/// run makes it ready. No allocation, never throws.
FluoroTick advance_fluoro(const FluoroModel& model, const FluoroInputs& inputs, FluoroState& state, double t_now_s);

/// Takes the frame rendered for the last tick (`measured`: pixels log-domain values): stores it
/// for last-image-hold and, in a cine run, in the cine store; applies the mode (DSA mask and
/// subtraction, roadmap building or overlay) and fills state.shown and state.display.
void record_fluoro_frame(const FluoroModel& model, const FluoroInputs& inputs, const float* measured, FluoroState& state);

/// Decodes cine frame k (0 .. cine_count - 1) into `out` (pixels values, log domain, steps of
/// 1/4096). Returns false for k out of range.
bool cine_frame(const FluoroModel& model, const FluoroState& state, int32_t k, float* out);

}  // namespace vasculab
