// DRR ray casting against analytic chords, symmetry, the direction matrix, and plastimatch itself.
#include "vasculab/simulator/drr.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>

#include "expect_input_error.h"
#include "test_support.h"
#include "vasculab/modeller/image_io.h"
#include "vasculab/modeller/phantom.h"

namespace vasculab {
namespace {

namespace fs = std::filesystem;

AttenuationVolume uniform_volume(const ImageGeometry& g, float mu) {
  AttenuationVolume v;
  v.geometry = g;
  v.mu_per_mm.assign(g.voxel_count(), mu);
  return v;
}

// the chord of the ray source -> pixel through the voxel box of g, by slabs in the box's own frame
double analytic_chord(const ImageGeometry& g, const Vec3& a, const Vec3& b) {
  const Mat3 d = g.direction;  // orthonormal: columns are the box's axes
  const Vec3 lo = -0.5 * g.spacing_mm, hi = (Vec3(g.size[0], g.size[1], g.size[2]).array() - 0.5).matrix().cwiseProduct(g.spacing_mm);
  const Vec3 pa = d.transpose() * (a - g.origin_mm), pb = d.transpose() * (b - g.origin_mm);
  double t0 = 0.0, t1 = 1.0;
  for (int k = 0; k < 3; ++k) {
    const double dk = pb[k] - pa[k];
    if (std::abs(dk) < 1e-15) {
      if (pa[k] < lo[k] || pa[k] > hi[k]) return 0.0;
      continue;
    }
    double s0 = (lo[k] - pa[k]) / dk, s1 = (hi[k] - pa[k]) / dk;
    if (s0 > s1) std::swap(s0, s1);
    t0 = std::max(t0, s0);
    t1 = std::min(t1, s1);
  }
  return t1 > t0 ? (t1 - t0) * (b - a).norm() : 0.0;
}

CArmGeometry small_pose(const Vec3& iso, double lao, double cran) {
  CArmGeometry g;
  g.sad_mm = 400.0;
  g.sid_mm = 600.0;
  g.detector_px = {{48, 40}};
  g.detector_mm = {{150.0, 125.0}};
  g.isocentre_mm = iso;
  g.lao_deg = lao;
  g.cranial_deg = cran;
  return g;
}

TEST(Drr, UniformBoxGivesMuTimesTheAnalyticChord) {
  ImageGeometry g;
  g.size = {{30, 24, 20}};
  g.spacing_mm = Vec3(1.2, 1.5, 2.0);
  g.origin_mm = Vec3(-15.0, 4.0, 7.0);
  g.direction = Eigen::AngleAxisd(0.4, Vec3(1.0, 2.0, -0.5).normalized()).toRotationMatrix();
  const float mu = 0.02f;
  const AttenuationVolume vol = uniform_volume(g, mu);
  for (const auto& [lao, cran] : std::vector<std::pair<double, double>>{{0, 0}, {30, 15}, {-70, -35}, {90, 0}}) {
    const ProjectionFrame f = resolve(small_pose(volume_centre_mm(g) + Vec3(3.0, -2.0, 1.0), lao, cran));
    DrrImage img;
    render_drr(vol, f, DrrOptions{}, img);
    int hits = 0;
    for (int v = 0; v < f.height; ++v)
      for (int u = 0; u < f.width; ++u) {
        const PixelRay r = pixel_ray(f, u, v);
        const double want = mu * analytic_chord(g, r.origin, r.p_pixel_mm);
        EXPECT_NEAR(img.at(u, v), want, 2e-5 + 1e-5 * want) << "lao " << lao << " cranial " << cran << " pixel " << u << "," << v;
        hits += want > 0.0;
      }
    EXPECT_GT(hits, f.width * f.height / 10);
    EXPECT_LT(hits, f.width * f.height);  // some rays miss: the silhouette's edge is tested
  }
}

TEST(Drr, SegmentIntegralEndsWhereTheSegmentEnds) {
  ImageGeometry g;
  g.size = {{10, 10, 10}};
  const AttenuationVolume vol = uniform_volume(g, 0.5f);
  // from outside (x = -5) to the middle of voxel 3 (x = 3): the box starts at x = -0.5
  EXPECT_NEAR(line_integral_exact(vol, Vec3(-5.0, 4.2, 4.7), Vec3(3.0, 4.2, 4.7)), 0.5 * 3.5, 1e-5);
  EXPECT_NEAR(line_integral_exact(vol, Vec3(-5.0, 4.2, 40.0), Vec3(30.0, 4.2, 40.0)), 0.0, 0.0);
}

// a seeded random volume symmetric under x -> -x about its centre
AttenuationVolume symmetric_volume() {
  ImageGeometry g;
  g.size = {{24, 20, 16}};
  g.spacing_mm = Vec3(2.0, 2.0, 2.5);
  g.origin_mm = Vec3(-23.0, -19.0, -18.75);
  AttenuationVolume v = uniform_volume(g, 0.0f);
  std::mt19937 gen(11u);
  std::uniform_real_distribution<float> mu(0.0f, 0.05f);
  for (int64_t k = 0; k < 16; ++k)
    for (int64_t j = 0; j < 20; ++j)
      for (int64_t i = 0; i < 12; ++i) {
        const float m = mu(gen);
        v.mu_per_mm[g.offset(i, j, k)] = m;
        v.mu_per_mm[g.offset(23 - i, j, k)] = m;
      }
  return v;
}

TEST(Drr, LaoAndRaoOfAMirrorSymmetricVolumeAreMirrorImages) {
  const AttenuationVolume vol = symmetric_volume();
  for (double theta : {25.0, 60.0}) {
    DrrImage lao, rao;
    render_drr(vol, resolve(small_pose(volume_centre_mm(vol.geometry), theta, 10.0)), DrrOptions{}, lao);
    render_drr(vol, resolve(small_pose(volume_centre_mm(vol.geometry), -theta, 10.0)), DrrOptions{}, rao);
    double peak = 0.0;
    for (int v = 0; v < lao.height; ++v)
      for (int u = 0; u < lao.width; ++u) {
        EXPECT_NEAR(lao.at(u, v), rao.at(lao.width - 1 - u, v), 1e-4) << theta << " " << u << "," << v;
        peak = std::max(peak, static_cast<double>(lao.at(u, v)));
      }
    EXPECT_GT(peak, 0.5);
  }
}

// the copy of `v` with an identity direction and the same physical placement (D diagonal +-1)
AttenuationVolume identity_direction_copy(const AttenuationVolume& v) {
  const ImageGeometry& g = v.geometry;
  AttenuationVolume c = v;
  c.geometry.direction = Mat3::Identity();
  Vec3 far_index(0, 0, 0);
  for (int a = 0; a < 3; ++a)
    if (g.direction(a, a) < 0) far_index[a] = g.size[a] - 1;
  c.geometry.origin_mm = g.index_to_physical(far_index);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const int64_t si = g.direction(0, 0) < 0 ? g.size[0] - 1 - i : i, sj = g.direction(1, 1) < 0 ? g.size[1] - 1 - j : j,
                      sk = g.direction(2, 2) < 0 ? g.size[2] - 1 - k : k;
        c.mu_per_mm[g.offset(i, j, k)] = v.mu_per_mm[g.offset(si, sj, sk)];
      }
  return c;
}

TEST(Drr, DirectionMatrixIsHonoured) {
  AttenuationVolume flipped = symmetric_volume();
  std::mt19937 gen(3u);
  std::uniform_real_distribution<float> mu(0.0f, 0.05f);
  for (float& m : flipped.mu_per_mm) m = mu(gen);  // not symmetric any more
  flipped.geometry.direction = Vec3(-1.0, -1.0, 1.0).asDiagonal();
  const AttenuationVolume plain = identity_direction_copy(flipped);
  // the same body: a point's voxel value agrees
  EXPECT_TRUE(flipped.geometry.index_to_physical(Vec3(0, 0, 0)).isApprox(plain.geometry.index_to_physical(Vec3(23, 19, 0))));
  const CArmGeometry pose = small_pose(volume_centre_mm(plain.geometry) + Vec3(4, 0, -3), 35.0, -20.0);
  for (DrrAlgorithm alg : {DrrAlgorithm::kExact, DrrAlgorithm::kTrilinear}) {
    DrrOptions o;
    o.algorithm = alg;
    DrrImage a, b;
    render_drr(flipped, resolve(pose), o, a);
    render_drr(plain, resolve(pose), o, b);
    for (size_t i = 0; i < a.line_integral.size(); ++i) ASSERT_NEAR(a.line_integral[i], b.line_integral[i], 1e-4) << i;
  }
}

TEST(Drr, TrilinearAgreesWithExactOnASmoothVolume) {
  ImageGeometry g;
  g.size = {{40, 40, 40}};
  g.origin_mm = Vec3(-19.5, -19.5, -19.5);
  AttenuationVolume v = uniform_volume(g, 0.0f);
  for (int64_t k = 0; k < 40; ++k)
    for (int64_t j = 0; j < 40; ++j)
      for (int64_t i = 0; i < 40; ++i) {
        const Vec3 p = g.index_to_physical(Vec3(i, j, k));
        v.mu_per_mm[g.offset(i, j, k)] = static_cast<float>(0.02 * std::exp(-p.squaredNorm() / 200.0));
      }
  DrrOptions tri;
  tri.algorithm = DrrAlgorithm::kTrilinear;
  DrrImage a, b;
  // AP on an odd detector: pixel (24, 20) is the central ray, along y through x = z = 0, where
  // the integral of the Gaussian over the box's |y| <= 20 mm is 0.02 sqrt(200 pi) erf(20 / sqrt(200))
  CArmGeometry ap = small_pose(Vec3::Zero(), 0.0, 0.0);
  ap.detector_px = {{49, 41}};
  render_drr(v, resolve(ap), DrrOptions{}, a);
  render_drr(v, resolve(ap), tri, b);
  const double want = 0.02 * std::sqrt(3.14159265358979 * 200.0) * std::erf(20.0 / std::sqrt(200.0));
  EXPECT_NEAR(a.at(24, 20) / want, 1.0, 0.005);
  EXPECT_NEAR(b.at(24, 20) / want, 1.0, 0.005);
  const ProjectionFrame f = resolve(small_pose(Vec3::Zero(), 20.0, 10.0));
  render_drr(v, f, DrrOptions{}, a);
  render_drr(v, f, tri, b);
  for (size_t i = 0; i < a.line_integral.size(); ++i) EXPECT_NEAR(a.line_integral[i], b.line_integral[i], 0.01);
}

TEST(Drr, ThreadsCollimationAndTheCachedPose) {
  const AttenuationVolume vol = symmetric_volume();
  CArmGeometry pose = small_pose(volume_centre_mm(vol.geometry), 15.0, 5.0);
  DrrOptions one, three;
  one.threads = 1;
  three.threads = 3;
  DrrImage a, b;
  render_drr(vol, resolve(pose), one, a);
  render_drr(vol, resolve(pose), three, b);
  EXPECT_EQ(a.line_integral, b.line_integral);
  pose.collimation_px = {{5, 6, 30, 20}};
  render_drr(vol, resolve(pose), one, b);
  for (int v = 0; v < a.height; ++v)
    for (int u = 0; u < a.width; ++u) {
      if (u >= 5 && u < 30 && v >= 6 && v < 20)
        EXPECT_EQ(b.at(u, v), a.at(u, v));
      else
        EXPECT_TRUE(std::isinf(b.at(u, v)));
    }
  DrrRenderer r(vol, one);
  r.render(pose);
  EXPECT_FALSE(r.last_was_cached());
  r.render(pose);
  EXPECT_TRUE(r.last_was_cached());
  pose.lao_deg += 1.0;
  r.render(pose);
  EXPECT_FALSE(r.last_was_cached());
  EXPECT_EQ(r.renders(), 2);
  test::expect_input_error([&] { render_drr(vol, resolve(pose), DrrOptions{DrrAlgorithm::kExact, 0}, a); }, "--threads",
                           "accepted 1 or more");
}

TEST(Drr, HuConversions) {
  EXPECT_FLOAT_EQ(mu_per_mm_from_hu(0.0, HuMode::kPlastimatch), 0.022f);
  EXPECT_FLOAT_EQ(mu_per_mm_from_hu(1000.0, HuMode::kPlastimatch), 0.044f);
  EXPECT_FLOAT_EQ(mu_per_mm_from_hu(-799.0, HuMode::kPlastimatch), static_cast<float>(0.022 * 0.201));
  EXPECT_EQ(mu_per_mm_from_hu(-800.0, HuMode::kPlastimatch), 0.0f);  // plastimatch: strictly above -800
  EXPECT_EQ(mu_per_mm_from_hu(-1000.0, HuMode::kPhysical), 0.0f);
  EXPECT_EQ(mu_per_mm_from_hu(-3024.0, HuMode::kPhysical), 0.0f);
  EXPECT_FLOAT_EQ(mu_per_mm_from_hu(0.0, HuMode::kPhysical), 0.02059f);
  EXPECT_FLOAT_EQ(mu_per_mm_from_hu(-500.0, HuMode::kPhysical), 0.5f * 0.02059f);
  EXPECT_FLOAT_EQ(mu_per_mm_from_hu(kBoneHu, HuMode::kPhysical), static_cast<float>(0.3148 * 1.92 / 10.0));
  test::expect_input_error([] { parse_hu_mode("linear"); }, "--hu-mode", "accepted physical, plastimatch");
  test::expect_input_error([] { parse_drr_algorithm("siddon"); }, "--algorithm", "accepted exact, trilinear");
}

TEST(Drr, PfmRoundTrip) {
  DrrImage d;
  d.width = 3;
  d.height = 2;
  d.line_integral = {0.f, 1.f, 2.5f, 3.f, INFINITY, -1.f};
  const fs::path dir = test::scratch_dir(), p = dir / "a.pfm";
  write_pfm(d, p.string());
  const DrrImage e = read_pfm(p.string());
  EXPECT_EQ(e.width, 3);
  EXPECT_EQ(e.line_integral, d.line_integral);
  const fs::path bad = dir / "bad.pfm";
  std::FILE* f = std::fopen(bad.c_str(), "w");
  std::fputs("P6\n1 1\n255\n", f);
  std::fclose(f);
  test::expect_input_error([&] { read_pfm(bad.string()); }, bad.string(), "not a one-channel little-endian PFM");
}

// ---- against plastimatch --------------------------------------------------------------------------

bool have_plastimatch() { return fs::exists("/usr/bin/plastimatch"); }

std::string v3(const Vec3& v) {
  char b[160];
  std::snprintf(b, sizeof b, "\"%.17g %.17g %.17g\"", v.x(), v.y(), v.z());
  return b;
}

// runs plastimatch drr -i exact on `mha` in the plastimatch-style pose `g`
DrrImage plastimatch_drr(const fs::path& mha, const CArmGeometry& g, const fs::path& dir) {
  char dims[200];
  std::snprintf(dims, sizeof dims, "-r \"%d %d\" -z \"%.17g %.17g\"", g.detector_px[0], g.detector_px[1], g.detector_mm[0],
                g.detector_mm[1]);
  const std::string cmd = "plastimatch drr -i exact -t pfm --sad " + std::to_string(g.sad_mm) + " --sid " + std::to_string(g.sid_mm) +
                          " " + dims + " -o " + v3(g.isocentre_mm) + " -n " + v3(g.normal) + " --vup " + v3(g.vup) + " -O '" +
                          (dir / "p_").string() + "' '" + mha.string() + "' > '" + (dir / "log.txt").string() + "' 2>&1";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  return read_pfm((dir / "p_0000.pfm").string());
}

struct Agreement {
  double ncc = 0, scale = 0, rel_mae = 0;
};
// plastimatch's image b against ours a: NCC, the least-squares scale s (b ~ s a), mean |s a - b| / mean b
Agreement agreement(const DrrImage& a, const DrrImage& b) {
  double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
  const double n = static_cast<double>(a.line_integral.size());
  for (size_t i = 0; i < a.line_integral.size(); ++i) {
    const double x = a.line_integral[i], y = b.line_integral[i];
    sa += x, sb += y, saa += x * x, sbb += y * y, sab += x * y;
  }
  Agreement r;
  r.ncc = (sab - sa * sb / n) / std::sqrt((saa - sa * sa / n) * (sbb - sb * sb / n));
  r.scale = sab / saa;
  double mae = 0;
  for (size_t i = 0; i < a.line_integral.size(); ++i) mae += std::abs(r.scale * a.line_integral[i] - b.line_integral[i]);
  r.rel_mae = mae / sb;
  return r;
}

CArmGeometry plastimatch_pose(const Vec3& iso, const Vec3& normal, const Vec3& vup, double detector_mm) {
  CArmGeometry g;
  g.use_normal = true;
  g.axes = DetectorAxes::kPlastimatch;
  g.sad_mm = 1000.0;
  g.sid_mm = 1500.0;
  g.detector_px = {{128, 96}};
  g.detector_mm = {{detector_mm, detector_mm * 0.75}};
  g.isocentre_mm = iso;
  g.normal = normal;
  g.vup = vup;
  return g;
}

void compare_with_plastimatch(const AnyImage& ct, const AnyImage& ct_for_plastimatch, const std::vector<CArmGeometry>& poses,
                              const std::string& what) {
  const fs::path dir = test::scratch_dir();
  write_image(ct_for_plastimatch, dir / "ct.mha");
  const AttenuationVolume mu = make_attenuation_volume(ct, HuMode::kPlastimatch);
  for (const CArmGeometry& g : poses) {
    DrrImage ours;
    render_drr(mu, resolve(g), DrrOptions{}, ours);
    const DrrImage theirs = plastimatch_drr(dir / "ct.mha", g, dir);
    ASSERT_EQ(theirs.width, ours.width);
    ASSERT_EQ(theirs.height, ours.height);
    const Agreement a = agreement(ours, theirs);
    std::printf("%s, normal %g,%g,%g: NCC %.6f, plastimatch = %.5f x ours, relative MAE %.4f\n", what.c_str(), g.normal.x(),
                g.normal.y(), g.normal.z(), a.ncc, a.scale, a.rel_mae);
    EXPECT_GE(a.ncc, 0.999) << what;
    EXPECT_LE(a.rel_mae, 0.02) << what;
    EXPECT_NEAR(a.scale, 0.1, 0.002) << what << ": plastimatch's unit is 1/10 of ours";
  }
}

TEST(DrrVsPlastimatch, Phantom) {
  if (!have_plastimatch()) GTEST_SKIP() << "/usr/bin/plastimatch is absent (apt-get install plastimatch); skipping";
  PhantomOptions po;
  po.size = {{64, 64, 75}};
  po.spacing_mm = Vec3(4.0, 4.0, 4.0);
  const Phantom ph = make_phantom(po);
  const Vec3 c = volume_centre_mm(ph.ct.geometry);
  const double s = std::sqrt(0.5);
  compare_with_plastimatch(ph.ct, ph.ct,
                           {plastimatch_pose(c, Vec3(0, 1, 0), Vec3(0, 0, 1), 400.0),
                            plastimatch_pose(c + Vec3(10, -5, 20), Vec3(-s, s, 0), Vec3(0, 0, 1), 400.0),
                            plastimatch_pose(c, Vec3(1, 0, 0.3), Vec3(0, 0, 1), 500.0)},
                           "phantom");
}

TEST(DrrVsPlastimatch, NonIdentityDirection) {
  if (!have_plastimatch()) GTEST_SKIP() << "/usr/bin/plastimatch is absent (apt-get install plastimatch); skipping";
  PhantomOptions po;
  po.size = {{48, 48, 60}};
  po.spacing_mm = Vec3(5.0, 5.0, 5.0);
  const Phantom ph = make_phantom(po);
  // our input: the phantom's voxels with i and j reversed and direction diag(-1,-1,1), the same body
  Image<int16_t> flipped = ph.ct;
  const ImageGeometry& g = ph.ct.geometry;
  flipped.geometry.direction = Vec3(-1, -1, 1).asDiagonal();
  flipped.geometry.origin_mm = g.index_to_physical(Vec3(g.size[0] - 1, g.size[1] - 1, 0));
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) flipped.at(i, j, k) = ph.ct.at(g.size[0] - 1 - i, g.size[1] - 1 - j, k);
  const Vec3 c = volume_centre_mm(g);
  compare_with_plastimatch(flipped, ph.ct,
                           {plastimatch_pose(c, Vec3(0, 1, 0), Vec3(0, 0, 1), 400.0),
                            plastimatch_pose(c, Vec3(0.5, 0.8, -0.2), Vec3(0, 0, 1), 400.0)},
                           "direction diag(-1,-1,1)");
}

TEST(DrrVsPlastimatch, VmtkAorta) {
  if (!have_plastimatch()) GTEST_SKIP() << "/usr/bin/plastimatch is absent (apt-get install plastimatch); skipping";
  VASCULAB_REQUIRE_DATA("vmtk-aorta/aorta.mha");
  const AnyImage ct = read_image(test::data_dir() / "vmtk-aorta/aorta.mha");
  // aorta.mha has direction diag(-1,-1,1): plastimatch gets the identity-direction copy
  const Image<float>& f = std::get<Image<float>>(ct);
  const ImageGeometry& g = f.geometry;
  ASSERT_TRUE(g.direction.isApprox(Mat3(Vec3(-1, -1, 1).asDiagonal())));
  Image<float> plain = f;
  plain.geometry.direction.setIdentity();
  plain.geometry.origin_mm = g.index_to_physical(Vec3(g.size[0] - 1, g.size[1] - 1, 0));
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) plain.at(i, j, k) = f.at(g.size[0] - 1 - i, g.size[1] - 1 - j, k);
  const Vec3 c = volume_centre_mm(g);
  compare_with_plastimatch(ct, AnyImage(plain),
                           {plastimatch_pose(c, Vec3(0, 1, 0), Vec3(0, 0, 1), 500.0),
                            plastimatch_pose(c, Vec3(0.6, 0.8, 0), Vec3(0, 0, 1), 500.0)},
                           "vmtk aorta");
}

}  // namespace
}  // namespace vasculab

namespace vasculab {
namespace {

// air about a body: rays cross only the body's box, and give exactly the whole grid's integrals
TEST(Drr, RaysThroughTheBodysBoxAloneGiveTheWholeGridsIntegrals) {
  ImageGeometry g;
  g.size = {{40, 36, 30}};
  g.spacing_mm = Vec3(2.0, 2.0, 2.5);
  g.origin_mm = Vec3(-40.0, -35.0, -37.0);
  Image<int16_t> ct(g, -1000);
  // a water ball of radius 20 mm with a bone core, off centre, in air with +-30 HU noise
  uint32_t seed = 7;
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3 p = g.index_to_physical(Vec3(i, j, k)) - Vec3(6.0, -4.0, 3.0);
        seed = seed * 1664525u + 1013904223u;
        const int noise = static_cast<int>(seed >> 26) - 32;  // -32..31
        ct.at(i, j, k) = static_cast<int16_t>(p.norm() < 8.0 ? 1200 : p.norm() < 20.0 ? noise : -1000 + std::min(noise, 40));
      }
  const AttenuationVolume vol = make_attenuation_volume(AnyImage(ct), HuMode::kPhysical);
  ASSERT_TRUE(vol.has_nonzero_box);
  for (int a = 0; a < 3; ++a) {
    EXPECT_GT(vol.nonzero_lo[a], 0) << a;
    EXPECT_LT(vol.nonzero_hi[a], g.size[a]) << a;
  }
  EXPECT_EQ(mu_per_mm_from_hu(-960.0, HuMode::kPhysical), 0.0f);
  EXPECT_GT(mu_per_mm_from_hu(-940.0, HuMode::kPhysical), 0.0f);
  for (const auto& [lao, cran] : std::vector<std::pair<double, double>>{{0, 0}, {35, 20}, {-80, -10}}) {
    const ProjectionFrame f = resolve(small_pose(volume_centre_mm(g), lao, cran));
    DrrImage img;
    render_drr(vol, f, DrrOptions{}, img);
    int hits = 0;
    for (int v = 0; v < f.height; ++v)
      for (int u = 0; u < f.width; ++u) {
        const PixelRay r = pixel_ray(f, u, v);
        const double want = line_integral_exact(vol, r.origin, r.p_pixel_mm);  // every voxel of the grid
        EXPECT_NEAR(img.at(u, v), want, 1e-5 + 1e-5 * want) << lao << " " << cran << " " << u << "," << v;
        hits += want > 0.1;
      }
    EXPECT_GT(hits, 50);
  }
}

}  // namespace
}  // namespace vasculab
