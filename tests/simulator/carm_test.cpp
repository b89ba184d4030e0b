// C-arm geometry: where the source, detector and pixels go in the LPS frame, checked against the
// construction of each pose by hand (points on the central ray, perpendicular offsets).
#include "vasculab/simulator/carm.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "expect_input_error.h"

namespace vasculab {
namespace {

constexpr double kPi = 3.14159265358979323846;

CArmGeometry base() {
  CArmGeometry g;
  g.sad_mm = 750.0;
  g.sid_mm = 1100.0;
  g.detector_px = {{200, 160}};
  g.detector_mm = {{300.0, 240.0}};
  g.isocentre_mm = Vec3(10.0, -20.0, 30.0);
  return g;
}

TEST(CArm, IsocentreProjectsToTheDetectorCentreInEveryPose) {
  for (double lao : {-120.0, -30.0, 0.0, 45.0, 90.0})
    for (double cran : {-40.0, 0.0, 25.0})
      for (double rot : {0.0, 33.0}) {
        CArmGeometry g = base();
        g.lao_deg = lao;
        g.cranial_deg = cran;
        g.rotation_deg = rot;
        g.zoom = 1.7;
        g.table_mm = Vec3(5.0, 7.0, -9.0);
        const DetectorPoint p = project_point(g, g.isocentre_mm - g.table_mm);
        EXPECT_NEAR(p.u_px, 99.5, 1e-9);
        EXPECT_NEAR(p.v_px, 79.5, 1e-9);
        EXPECT_NEAR(p.depth_mm, 750.0, 1e-9);
        const ProjectionFrame f = resolve(g);
        EXPECT_NEAR((f.p_source_mm - f.p_isocentre_mm).norm(), 750.0, 1e-9);
        EXPECT_NEAR((f.p_detector_centre_mm - f.p_source_mm).norm(), 1100.0, 1e-9);
      }
}

TEST(CArm, ZeroPoseIsApWithTheSourcePosterior) {
  const ProjectionFrame f = resolve(base());
  EXPECT_TRUE(f.p_source_mm.isApprox(Vec3(10.0, -20.0 + 750.0, 30.0)));
  EXPECT_TRUE(f.p_detector_centre_mm.isApprox(Vec3(10.0, -20.0 - 350.0, 30.0)));
  // clinical display: patient left (+x) on the right, head (+z) up
  const Vec3 iso = base().isocentre_mm;
  EXPECT_GT(project_point(f, iso + Vec3(20.0, 0.0, 0.0)).u_px, 99.5 + 1.0);
  EXPECT_LT(project_point(f, iso + Vec3(0.0, 0.0, 20.0)).v_px, 79.5 - 1.0);
  // a point 20 mm left of the isocentre lands 20 * SID/SAD mm right of the centre
  EXPECT_NEAR(project_point(f, iso + Vec3(20.0, 0.0, 0.0)).u_px, 99.5 + 20.0 * 1100.0 / 750.0 / 1.5, 1e-9);
}

TEST(CArm, Lao90PutsTheDetectorAtPatientLeftAndCranialTowardsTheHead) {
  CArmGeometry g = base();
  g.lao_deg = 90.0;
  ProjectionFrame f = resolve(g);
  EXPECT_TRUE(f.p_detector_centre_mm.isApprox(g.isocentre_mm + Vec3(350.0, 0.0, 0.0)));
  EXPECT_TRUE(f.p_source_mm.isApprox(g.isocentre_mm - Vec3(750.0, 0.0, 0.0)));
  g.lao_deg = -90.0;  // RAO 90
  f = resolve(g);
  EXPECT_TRUE(f.p_detector_centre_mm.isApprox(g.isocentre_mm - Vec3(350.0, 0.0, 0.0)));
  g.lao_deg = 0.0;
  g.cranial_deg = 30.0;
  f = resolve(g);
  const Vec3 d = (f.p_detector_centre_mm - g.isocentre_mm) / 350.0;
  EXPECT_NEAR(d.z(), std::sin(30.0 * kPi / 180.0), 1e-12);
  EXPECT_NEAR(d.y(), -std::cos(30.0 * kPi / 180.0), 1e-12);
  EXPECT_NEAR(d.x(), 0.0, 1e-12);
}

TEST(CArm, PixelRaysStartAtTheSourceAndProjectBackToTheirPixel) {
  std::mt19937 gen(5u);
  std::uniform_real_distribution<double> pix(-0.5, 199.5), frac(0.1, 1.0);
  CArmGeometry g = base();
  g.lao_deg = 37.0;
  g.cranial_deg = -21.0;
  g.rotation_deg = 12.0;
  g.zoom = 1.25;
  const ProjectionFrame f = resolve(g);
  for (int k = 0; k < 200; ++k) {
    const double u = pix(gen), v = 0.8 * pix(gen);
    const PixelRay r = pixel_ray(f, u, v);
    EXPECT_TRUE(r.origin.isApprox(f.p_source_mm));
    EXPECT_NEAR(r.direction.norm(), 1.0, 1e-12);
    // the pixel centre lies on the detector plane
    EXPECT_NEAR((r.p_pixel_mm - f.p_detector_centre_mm).dot(f.normal), 0.0, 1e-9);
    const Vec3 p = r.origin + frac(gen) * (r.p_pixel_mm - r.origin);
    const DetectorPoint q = project_point(f, p);
    EXPECT_NEAR(q.u_px, u, 1e-8);
    EXPECT_NEAR(q.v_px, v, 1e-8);
  }
  EXPECT_TRUE(std::isnan(project_point(f, f.p_source_mm + 10.0 * f.normal).u_px));
}

TEST(CArm, TableZoomAndRotation) {
  CArmGeometry g = base();
  const Vec3 p = g.isocentre_mm + Vec3(12.0, 30.0, -8.0);
  // moving the table by t moves the patient by t: the same as the point moved by t
  CArmGeometry moved = g;
  moved.table_mm = Vec3(4.0, -6.0, 9.0);
  const DetectorPoint a = project_point(moved, p), b = project_point(g, p + moved.table_mm);
  EXPECT_NEAR(a.u_px, b.u_px, 1e-9);
  EXPECT_NEAR(a.v_px, b.v_px, 1e-9);
  // zoom 2 doubles distances from the centre in pixels
  CArmGeometry z = g;
  z.zoom = 2.0;
  EXPECT_NEAR(project_point(z, p).u_px - 99.5, 2.0 * (project_point(g, p).u_px - 99.5), 1e-9);
  // rotation 90: what was right of the centre is now above it (counter-clockwise)
  CArmGeometry r = g;
  r.rotation_deg = 90.0;
  r.detector_px = {{160, 160}};
  r.detector_mm = {{240.0, 240.0}};
  const DetectorPoint q = project_point(r, g.isocentre_mm + Vec3(20.0, 0.0, 0.0));
  EXPECT_NEAR(q.u_px, 79.5, 1e-9);
  EXPECT_LT(q.v_px, 79.5 - 1.0);
}

TEST(CArm, PlastimatchStyleFrame) {
  CArmGeometry g;
  g.use_normal = true;
  g.axes = DetectorAxes::kPlastimatch;
  g.sad_mm = 1000.0;
  g.sid_mm = 1500.0;
  g.detector_px = {{32, 24}};
  g.detector_mm = {{200.0, 150.0}};
  g.normal = Vec3(0.0, 2.0, 0.0);  // not unit: normalised
  g.vup = Vec3(0.0, 0.3, 1.0);     // not orthogonal: orthogonalised
  const ProjectionFrame f = resolve(g);
  // the source on the normal's side; plastimatch's beam's eye view has patient left on the left
  EXPECT_TRUE(f.p_source_mm.isApprox(Vec3(0.0, 1000.0, 0.0)));
  EXPECT_TRUE(f.u_axis.isApprox(Vec3(-1.0, 0.0, 0.0)));
  EXPECT_TRUE(f.v_axis.isApprox(Vec3(0.0, 0.0, -1.0)));
  EXPECT_DOUBLE_EQ(f.du_mm, 6.25);
  // the clinical axes of the same pose mirror u
  g.axes = DetectorAxes::kClinical;
  EXPECT_TRUE(resolve(g).u_axis.isApprox(Vec3(1.0, 0.0, 0.0)));
}

TEST(CArm, BadGeometryNamesTheOption) {
  using test::expect_input_error;
  CArmGeometry g = base();
  g.sid_mm = 700.0;
  expect_input_error([&] { validate(g); }, "--sid", "must exceed the SAD");
  g = base();
  g.cranial_deg = 95.0;
  expect_input_error([&] { validate(g); }, "--cranial", "-90 to 90");
  g = base();
  g.collimation_px = {{10, 10, 5, 20}};
  expect_input_error([&] { validate(g); }, "--collimation", "0 <= u0 < u1 <= 200");
  g = base();
  g.use_normal = true;
  g.normal = Vec3(0.0, 0.0, 2.0);
  expect_input_error([&] { validate(g); }, "--vup", "parallel to the normal");
  g = base();
  g.detector_px = {{0, 10}};
  expect_input_error([&] { resolve(g); }, "--detector-pixels", "1 to 16384");
  g = base();
  g.zoom = 0.5;
  expect_input_error([&] { validate(g); }, "--zoom", "magnification of 1 to 100");
}

TEST(CArm, ZoomPresets) {
  EXPECT_DOUBLE_EQ(parse_zoom("1.5", 300.0), 1.5);
  EXPECT_DOUBLE_EQ(parse_zoom("20cm", 300.0), 1.5);
  EXPECT_DOUBLE_EQ(parse_zoom("30cm", 300.0), 1.0);
  test::expect_input_error([] { parse_zoom("48cm", 300.0); }, "--zoom", "magnification of 0.625");
  test::expect_input_error([] { parse_zoom("big", 300.0); }, "--zoom", "\"big\" is not a zoom");
  test::expect_input_error([] { parse_zoom("0", 300.0); }, "--zoom", "accepted a magnification");
}

}  // namespace
}  // namespace vasculab
