// The session's fluoroscopy: the pinhole camera agrees with the C-arm's own projection; an
// instrument darkens the pixels it crosses; contrast injected into the left renal artery darkens
// the artery's projection and not the right renal's; a pose change re-renders the background once.
#include "vasculab/simulator/fluoro_view.h"

#include <gtest/gtest.h>

#include "test_support.h"
#include "vasculab/modeller/phantom.h"

namespace vasculab {
namespace {

using Eigen::Vector3d;

TEST(FluoroView, ThePinholeCameraProjectsAsTheCArmDoes) {
  for (double lao : {0.0, 30.0, -45.0})
    for (double cra : {0.0, 20.0}) {
      CArmGeometry g;
      g.detector_px = {200, 150};
      g.lao_deg = lao;
      g.cranial_deg = cra;
      g.isocentre_mm = Vector3d(5, -10, 40);
      g.table_mm = Vector3d(3, 0, -7);
      const ProjectionFrame f = resolve(g);
      const PinholeCamera cam = pinhole_of(f);
      for (const Vector3d& p : {Vector3d(0, 0, 0), Vector3d(40, -30, 90), Vector3d(-60, 25, -20)}) {
        const DetectorPoint want = project_point(f, p);
        const Eigen::Vector3d h = cam.P * p.homogeneous();
        EXPECT_NEAR(h.x() / h.z(), want.u_px, 1e-9) << lao << " " << cra;
        EXPECT_NEAR(h.y() / h.z(), want.v_px, 1e-9) << lao << " " << cra;
      }
    }
}

struct Scene {
  Phantom phantom;
};
const Scene& scene() {
  static const Scene s = [] {
    Scene sc;
    PhantomOptions po;
    po.size = {100, 70, 150};
    po.spacing_mm = Vector3d(2, 2, 2);
    po.noise_hu = 0;
    sc.phantom = make_phantom(po);
    return sc;
  }();
  return s;
}

FluoroViewOptions options_for(const Phantom& p) {
  FluoroViewOptions o;
  o.carm.isocentre_mm = volume_centre_mm(p.ct.geometry);
  o.detector.width = o.detector.height = 128;
  o.detector.noise = DetectorNoise::kNone;
  o.detector.blur_sigma_px = 0.0;
  o.carm.detector_mm = {400.0, 400.0};
  o.contrast.root_mm = p.centreline.nodes.front().position_mm;
  return o;
}

Vector3d landmark(const Phantom& p, const std::string& name) {
  for (const Landmark& l : p.landmarks)
    if (l.name == name) return l.position_mm;
  ADD_FAILURE() << name;
  return Vector3d::Zero();
}

// the mean display value over the projected pixels of a branch's middle part
double mean_over_branch(const FluoroView& v, const std::vector<uint8_t>& img, const Phantom& p, const std::string& branch) {
  double sum = 0;
  int n = 0;
  for (const Centreline::Branch& b : p.centreline.branches) {
    if (b.name != branch) continue;
    for (size_t k = b.nodes.size() / 3; k < 2 * b.nodes.size() / 3; ++k) {
      const DetectorPoint q = project_point(v.frame(), p.centreline.nodes[static_cast<size_t>(b.nodes[k])].position_mm);
      const int u = static_cast<int>(std::lround(q.u_px)), w = static_cast<int>(std::lround(q.v_px));
      if (u < 0 || w < 0 || u >= v.width() || w >= v.height()) continue;
      sum += img[static_cast<size_t>(w) * v.width() + u];
      ++n;
    }
  }
  EXPECT_GT(n, 3) << branch;
  return n ? sum / n : 0.0;
}

TEST(FluoroView, ContrastInTheLeftRenalDarkensItAndNotTheRightRenal) {
  const Phantom& p = scene().phantom;
  FluoroView v(AnyImage(p.ct), p.centreline, options_for(p));
  const std::vector<uint8_t> before = v.render(0, 0, {}, {}, 0);
  const double left0 = mean_over_branch(v, before, p, "left_renal"), right0 = mean_over_branch(v, before, p, "right_renal");
  // 3 ml at 3 ml/s from just inside the left renal artery; the frame at the bolus's end (the
  // artery, about 1.4 ml, washes out within half a second of it at the phantom's renal flow)
  const Vector3d tip = landmark(p, "left_renal_ostium") + 5.0 * (landmark(p, "left_renal_target") - landmark(p, "left_renal_ostium")).normalized();
  for (int k = 0; k < 1000; ++k) v.step_contrast(true, tip, 3.0, 3.0, 1e-3);
  const std::vector<uint8_t> after = v.render(0, 0, {}, {}, 1);
  const double left1 = mean_over_branch(v, after, p, "left_renal"), right1 = mean_over_branch(v, after, p, "right_renal");
  std::printf("left renal %.1f -> %.1f, right renal %.1f -> %.1f (display grey, 255 white)\n", left0, left1, right0, right1);
  EXPECT_LT(left1, left0 - 20.0);
  EXPECT_NEAR(right1, right0, 0.5);
  EXPECT_EQ(v.background_renders(), 1);
  v.render(30, 0, {}, {}, 2);
  v.render(30, 0, {}, {}, 3);
  EXPECT_EQ(v.background_renders(), 2);
}

TEST(FluoroView, AWireDarkensThePixelsItCrosses) {
  const Phantom& p = scene().phantom;
  FluoroView v(AnyImage(p.ct), p.centreline, options_for(p));
  const Vector3d a = landmark(p, "left_renal_ostium"), b = a + Vector3d(0, 0, 60);
  InstrumentSpec wire = read_instrument(test::source_dir() / "scenarios" / "instruments" / "glidewire-035-angled.json");
  const std::vector<uint8_t> empty = v.render(0, 0, {}, {}, 0);
  const std::vector<uint8_t> with = v.render(0, 0, {{a, 0.5 * (a + b), b}}, {instrument_xray_of(wire)}, 0);
  const DetectorPoint m = project_point(v.frame(), 0.5 * (a + b));
  const size_t at = static_cast<size_t>(std::lround(m.v_px)) * v.width() + static_cast<size_t>(std::lround(m.u_px));
  EXPECT_LT(with[at], empty[at]);
  // far from the wire nothing changes
  EXPECT_EQ(with[0], empty[0]);
}

}  // namespace
}  // namespace vasculab
