// sim_state_io.cpp: a saved state restored into a fresh one steps on bit-identically; bytes that
// are not a state, truncated, corrupted or for another model are refused with the reason.
#include "vasculab/simulator/sim_state_io.h"

#include <gtest/gtest.h>

#include <cstring>
#include <random>

#include "malloc_count.h"
#include "test_scenes.h"
#include "vasculab/common/error.h"
#include "vasculab/common/hash.h"
#include "vasculab/modeller/bundle.h"
#include "vasculab/simulator/verify_physics.h"

namespace vasculab {
namespace {

using Eigen::Vector3d;


InstrumentModel model_on_floor() {
  InstrumentModel m;
  Sheath sh;
  sh.direction = Vector3d(1, 0, -0.1);
  sh.bend_towards = Vector3d(0, 1, 0);
  m.rods.push_back(make_rod_model(uniform_instrument(300, 5, 4, 0.9, 2e-3, 1e-6, "hydrophilic", 45.0, 6.0), sh, {}));
  return m;
}

// steps from..to with smooth push/pull and roll (the inputs made once, outside any counted part)
void drive(const InstrumentModel& m, const VesselModel& v, SimState& st, int from, int to) {
  static Inputs in = [] {
    Inputs i;
    i.instruments.resize(1);
    return i;
  }();
  in.instruments[0].depth_mode = InstrumentInput::Mode::kVelocity;
  in.instruments[0].roll_mode = InstrumentInput::Mode::kVelocity;
  for (int s = from; s < to; ++s) {
    in.instruments[0].depth_speed_mm_per_s = 25.0 + 20.0 * std::sin(0.01 * s);
    in.instruments[0].roll_speed_rad_per_s = 4.0 * std::cos(0.013 * s);
    step(m, v, in, st);
  }
}

TEST(SimStateIo, ARestoredStateStepsOnBitIdenticallyWithoutAllocating) {
  const VesselModel floor = test::floor_at_minus_one();
  const InstrumentModel m = model_on_floor();
  SimState a = init_state(m, {10.0});
  drive(m, floor, a, 0, 300);
  const std::string bytes = save_state(a);
  drive(m, floor, a, 300, 600);
  SimState b = init_state(m, {20.0});  // any state made for the model
  restore_state(m, bytes, b);
  EXPECT_EQ(b.steps, 300);
  drive(m, floor, b, 300, 300);  // (makes the inputs)
  test::start_counting_mallocs();
  drive(m, floor, b, 300, 600);
  const long allocations = test::stop_counting_mallocs();
  if (test::malloc_counting_available()) {
    EXPECT_EQ(allocations, 0);
  }
  ASSERT_EQ(a.rods[0].n, b.rods[0].n);
  EXPECT_EQ(0, std::memcmp(a.rods[0].q.data(), b.rods[0].q.data(), sizeof(double) * (4 * a.rods[0].n - 1)));
  EXPECT_EQ(a.rods[0].axial_force_N, b.rods[0].axial_force_N);
  EXPECT_EQ(a.stats.unconverged_steps, b.stats.unconverged_steps);
  EXPECT_EQ(a.contact_count, b.contact_count);
  EXPECT_EQ(save_state(a), save_state(b));
}

TEST(SimStateIo, BadBytesAreRefusedAndLeaveTheStateAlone) {
  const VesselModel floor = test::floor_at_minus_one();
  const InstrumentModel m = model_on_floor();
  SimState a = init_state(m, {10.0});
  drive(m, floor, a, 0, 100);
  const std::string bytes = save_state(a);
  SimState b = init_state(m, {20.0});
  const std::string before = save_state(b);
  auto refusal = [&](const std::string& text, const InstrumentModel& model) {
    try {
      restore_state(model, text, b);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(refusal("hello", m).find("not a saved simulation state"), std::string::npos);
  std::string corrupt = bytes;
  corrupt[corrupt.size() / 2] ^= 0x10;
  EXPECT_NE(refusal(corrupt, m).find("corrupted"), std::string::npos);
  // cut short, and re-hashed so that only the length is wrong
  std::string cut = bytes.substr(0, bytes.size() - 64 - 40);
  cut += sha256_hex(cut);
  EXPECT_NE(refusal(cut, m).find("truncated"), std::string::npos);
  InstrumentModel two = m;
  two.rods.push_back(m.rods[0]);
  EXPECT_NE(refusal(bytes, two).find("not made for this model"), std::string::npos);
  EXPECT_EQ(save_state(b), before);  // untouched by every refusal
}

}  // namespace
}  // namespace vasculab
