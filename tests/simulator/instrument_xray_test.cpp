// Instrument line integrals (instrument_xray.h) against analytic chords: 2 r across a cylinder,
// 2 (r_o - r_i) across a hollow tube's centre, 2 sqrt(r^2 - e^2) / sin(theta) obliquely, the full
// length end-on, a mitred elbow counted once, bands, and the footprint-culled image of a pinhole
// camera against per-pixel brute-force chords.
#include "vasculab/simulator/instrument_xray.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "malloc_count.h"
#include "vasculab/common/error.h"

namespace vasculab {
namespace {

constexpr double kPi = 3.14159265358979323846;

TEST(InstrumentXray, ChordAcrossACylinderIsTwiceTheRadiusAndShrinksOffAxis) {
  const Vec3 a(0, 0, -20), b(0, 0, 20);
  const Vec3 o(-100, 0, 3), d(1, 0, 0);
  EXPECT_NEAR(cylinder_chord_mm(o, d, a, b, 1.5), 3.0, 1e-12);
  const double e = 0.9;
  EXPECT_NEAR(cylinder_chord_mm(Vec3(-100, e, 3), d, a, b, 1.5), 2.0 * std::sqrt(1.5 * 1.5 - e * e), 1e-12);
  EXPECT_EQ(cylinder_chord_mm(Vec3(-100, 1.6, 3), d, a, b, 1.5), 0.0);
  EXPECT_EQ(cylinder_chord_mm(Vec3(-100, 0, 21), d, a, b, 1.5), 0.0);  // beyond the cap
  // the ray starts at t = 0: from inside, only the part ahead counts; behind, nothing
  EXPECT_NEAR(cylinder_chord_mm(Vec3(0, 0, 3), d, a, b, 1.5), 1.5, 1e-12);
  EXPECT_EQ(cylinder_chord_mm(Vec3(10, 0, 3), d, a, b, 1.5), 0.0);
}

TEST(InstrumentXray, HollowTubeAtItsCentreIsTwiceTheWall) {
  const Vec3 a(0, 0, -20), b(0, 0, 20), d(0, 1, 0);
  EXPECT_NEAR(tube_wall_chord_mm(Vec3(0, -50, 0), d, a, b, 1.0, 0.8), 2.0 * (1.0 - 0.8), 1e-12);
  // off centre past the lumen: the whole outer chord
  const double e = 0.9;
  EXPECT_NEAR(tube_wall_chord_mm(Vec3(e, -50, 0), d, a, b, 1.0, 0.8), 2.0 * std::sqrt(1.0 - e * e), 1e-12);
  // inside the lumen's shadow: outer less inner
  const double f = 0.5;
  EXPECT_NEAR(tube_wall_chord_mm(Vec3(f, -50, 0), d, a, b, 1.0, 0.8),
              2.0 * std::sqrt(1.0 - f * f) - 2.0 * std::sqrt(0.64 - f * f), 1e-12);
}

TEST(InstrumentXray, ObliqueChordIsTheCrossChordOverTheSineOfTheAngle) {
  const Vec3 a(0, 0, -100), b(0, 0, 100);
  const double r = 2.0;
  for (double theta_deg : {90.0, 60.0, 30.0, 10.0}) {
    const double th = theta_deg * kPi / 180.0;
    for (double e : {0.0, 1.0, 1.9}) {
      // a ray at angle theta to the axis, passing it at distance e (along y)
      const Vec3 d(std::sin(th), 0.0, std::cos(th));
      const Vec3 o = Vec3(0, e, 5) - 300.0 * d;
      EXPECT_NEAR(cylinder_chord_mm(o, d, a, b, r), 2.0 * std::sqrt(r * r - e * e) / std::sin(th), 1e-9)
          << theta_deg << " deg, e " << e;
    }
  }
}

TEST(InstrumentXray, AStraightWireSeenEndOnIsItsLength) {
  const Vec3 a(0, 0, 0), b(0, 0, 35), d(0, 0, 1);
  EXPECT_NEAR(cylinder_chord_mm(Vec3(0.1, 0.05, -500), d, a, b, 0.2), 35.0, 1e-12);
  EXPECT_EQ(cylinder_chord_mm(Vec3(0.25, 0, -500), d, a, b, 0.2), 0.0);
  EXPECT_NEAR(tube_wall_chord_mm(Vec3(0.9, 0, -500), d, a, b, 1.0, 0.8), 35.0, 1e-12);
  EXPECT_EQ(tube_wall_chord_mm(Vec3(0.5, 0, -500), d, a, b, 1.0, 0.8), 0.0);  // down the lumen
  // through an instrument of 7 segments end-on, mu 0.2: the line integral is 0.2 * length
  InstrumentXray x;
  x.outer_radius_mm = 0.2;
  x.mu_per_mm = 0.2;
  std::vector<Vec3> nodes;
  for (int k = 0; k <= 7; ++k) nodes.push_back(Vec3(0, 0, 5.0 * k));
  const Vec3 o(0.1, 0, -500);
  float out = 0.0f;
  accumulate_instrument_rays(x, nodes.data(), nodes.size(), &o, &d, 1, &out);
  EXPECT_NEAR(out, 0.2 * 35.0, 1e-5);
}

TEST(InstrumentXray, AMitredElbowIsCountedOnce) {
  // segments (-L,0,0) -> 0 -> (0,L,0), bent 90 degrees, cut along x + y = 0. A ray along +x at
  // y = e: L - e in the first piece, up to the mitre plane, then r + e across the second
  const double L = 20.0, r = 1.0;
  InstrumentXray x;
  x.outer_radius_mm = r;
  x.mu_per_mm = 1.0;
  const std::vector<Vec3> nodes = {Vec3(-L, 0, 0), Vec3(0, 0, 0), Vec3(0, L, 0)};
  for (double e : {-0.7, 0.0, 0.4}) {
    const Vec3 o(-L - 50.0, e, 0.0), d(1, 0, 0);
    float out = 0.0f;
    accumulate_instrument_rays(x, nodes.data(), nodes.size(), &o, &d, 1, &out);
    EXPECT_NEAR(out, L + r, 1e-5) << "e " << e;
  }
  // across the corner's diagonal, through the joint: a straight ray sees both halves once
  const Vec3 o(-50, 50, 0), d = Vec3(1, -1, 0).normalized();
  float out = 0.0f;
  accumulate_instrument_rays(x, nodes.data(), nodes.size(), &o, &d, 1, &out);
  // the elbow's outer corner is the mitre ellipse's far end at (r, -r): from (-r, r) to (r, -r)
  EXPECT_NEAR(out, 2.0 * std::sqrt(2.0) * r, 1e-5);
}

TEST(InstrumentXray, BandsReplaceTheWallAlongTheirArc) {
  // a straight catheter along z, tip at z = 0, proximal at z = 100; a solid 2 mm tip of mu 3 and a
  // 1 mm marker band 10..11 mm from the tip of mu 5 in the wall
  InstrumentXray x;
  x.outer_radius_mm = 1.0;
  x.inner_radius_mm = 0.6;
  x.mu_per_mm = 0.1;
  x.bands = {{0.0, 2.0, 3.0, true}, {10.0, 11.0, 5.0, false}};
  validate_instrument_xray(x);
  std::vector<Vec3> nodes;
  for (int k = 0; k <= 20; ++k) nodes.push_back(Vec3(0, 0, 100.0 - 5.0 * k));
  std::vector<Vec3> o, d;
  for (double z : {1.0, 5.0, 10.5, 30.0}) o.push_back(Vec3(-50, 0, z)), d.push_back(Vec3(1, 0, 0));
  std::vector<float> out(o.size(), 0.0f);
  accumulate_instrument_rays(x, nodes.data(), nodes.size(), o.data(), d.data(), o.size(), out.data());
  EXPECT_NEAR(out[0], 3.0 * 2.0, 1e-5);          // the solid tip
  EXPECT_NEAR(out[1], 0.1 * 2.0 * 0.4, 1e-5);    // the wall
  EXPECT_NEAR(out[2], 5.0 * 2.0 * 0.4, 1e-5);    // the band, in the wall
  EXPECT_NEAR(out[3], 0.1 * 2.0 * 0.4, 1e-5);
}

// a camera at (0, 0, -1000) looking along +z, 256 x 192 pixels of focal 4000 (0.25 mm per pixel at z = 0)
PinholeCamera camera() {
  Eigen::Matrix<double, 3, 4> P;
  const double f = 4000.0, cx = 127.5, cy = 95.5;
  Eigen::Matrix3d K;
  K << f, 0, cx, 0, f, cy, 0, 0, 1;
  Eigen::Matrix<double, 3, 4> Rt;
  Rt << 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 1000;
  P = K * Rt;
  return make_pinhole_camera(P, 256, 192);
}

TEST(InstrumentXray, CameraRaysPassThroughTheirPixelsPoints) {
  const PinholeCamera c = camera();
  EXPECT_NEAR((c.centre_mm - Vec3(0, 0, -1000)).norm(), 0.0, 1e-9);
  const Vec3 X(3.0, -2.0, 50.0);
  const Vec3 q = c.P.leftCols<3>() * X + c.P.col(3);
  const Vec3 ray = pixel_ray(c, q.x() / q.z(), q.y() / q.z());
  EXPECT_NEAR((ray - (X - c.centre_mm).normalized()).norm(), 0.0, 1e-12);
  EXPECT_THROW(make_pinhole_camera(Eigen::Matrix<double, 3, 4>::Zero(), 10, 10), InputError);
  EXPECT_THROW(make_pinhole_camera(c.P, 0, 10), InputError);
}

TEST(InstrumentXray, CameraImageMatchesBruteForceChordsPerPixel) {
  const PinholeCamera c = camera();
  InstrumentXray x;
  x.outer_radius_mm = 0.7;
  x.inner_radius_mm = 0.45;
  x.mu_per_mm = 0.3;
  x.bands = {{0.0, 3.0, 2.0, true}, {8.0, 9.0, 4.0, false}};
  // a bent catheter, partly out of the field of view
  std::vector<Vec3> nodes;
  for (int k = 0; k <= 40; ++k) {
    const double s = k * 1.5;
    nodes.push_back(Vec3(-45.0 + s, 10.0 * std::sin(s / 12.0), 20.0 + 5.0 * std::cos(s / 9.0)));
  }
  std::vector<float> fast(static_cast<size_t>(c.width * c.height), 0.0f), brute(fast.size(), 0.0f);
  if (test::malloc_counting_available()) test::start_counting_mallocs();
  accumulate_instrument(x, nodes.data(), nodes.size(), c, fast.data());
  if (test::malloc_counting_available()) {
    EXPECT_EQ(test::stop_counting_mallocs(), 0);
  }
  std::vector<Vec3> o(fast.size(), c.centre_mm), d(fast.size());
  for (int y = 0; y < c.height; ++y)
    for (int u = 0; u < c.width; ++u) d[static_cast<size_t>(y * c.width + u)] = pixel_ray(c, u, y);
  accumulate_instrument_rays(x, nodes.data(), nodes.size(), o.data(), d.data(), o.size(), brute.data());
  int lit = 0;
  for (size_t i = 0; i < fast.size(); ++i) {
    ASSERT_NEAR(fast[i], brute[i], 1e-5f * (1.0f + brute[i])) << "pixel " << i;
    if (brute[i] > 0.0f) ++lit;
  }
  EXPECT_GT(lit, 500);
  // the straight tube at the centre pixel column: a perpendicular ray through the axis sees 2 (ro - ri) mu
  std::vector<Vec3> straight = {Vec3(-30, 0, 0), Vec3(30, 0, 0)};
  InstrumentXray plain = x;
  plain.bands.clear();
  std::vector<float> img(fast.size(), 0.0f);
  accumulate_instrument(plain, straight.data(), straight.size(), c, img.data());
  // pixel (127.5, 95.5) is the axis; the ray of pixel row 95 / 96 misses it by 0.125 mm at z = 0
  const double e = 0.5 * 1000.0 / 4000.0;
  const double expect = 0.3 * (2.0 * std::sqrt(0.49 - e * e) - 2.0 * std::sqrt(0.2025 - e * e));
  EXPECT_NEAR(img[static_cast<size_t>(95 * c.width + 100)], expect, 2e-4);
}

TEST(InstrumentXray, BadInstrumentsAreRefusedNamingTheField) {
  auto refuses = [](const InstrumentXray& x, const std::string& field) {
    try {
      validate_instrument_xray(x);
      ADD_FAILURE() << "accepted " << field;
    } catch (const InputError& e) {
      EXPECT_EQ(e.subject(), "instrument");
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  InstrumentXray x;
  x.outer_radius_mm = 0.0;
  refuses(x, "outer_radius_mm");
  x = {};
  x.inner_radius_mm = x.outer_radius_mm;
  refuses(x, "inner_radius_mm");
  x = {};
  x.mu_per_mm = -1.0;
  refuses(x, "mu_per_mm");
  x = {};
  x.bands = {{5.0, 6.0, 1.0, false}, {5.5, 7.0, 1.0, false}};
  refuses(x, "bands[1]");
  x.bands = {{5.0, 6.0, -1.0, false}};
  refuses(x, "bands[0].mu_per_mm");
}

}  // namespace
}  // namespace vasculab
