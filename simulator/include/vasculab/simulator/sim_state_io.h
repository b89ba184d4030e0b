#pragma once
// A simulation state as bytes, and back: what a session saves to resume later, or to rewind to.
// Exact: a restored state steps on bit-identically on the same build and machine type (the
// bytes are the host's doubles and integers, not a portable format).
#include <string>

#include "vasculab/simulator/catheter.h"

namespace vasculab {

/// The physical part of `state` (every rod's active unknowns, rates, history, frames, rest state,
/// contact anchors, the last outputs, time and counters; not the solver's work space) as bytes,
/// headed "vasculab-simstate 2" and closed by the SHA-256 of what precedes it. Not for the
/// real-time loop: it allocates the returned string.
std::string save_state(const SimState& state);

/// Restores `bytes` (from save_state) into `state`, which must have been made by init_state for
/// `model` (its buffers are reused). InputError("state", ...) for bytes that are not a saved state,
/// are truncated or corrupted (the hash), or hold a different number of instruments or more
/// nodes than `model`'s pools; `state` is unchanged then.
void restore_state(const InstrumentModel& model, const std::string& bytes, SimState& state);

}  // namespace vasculab
