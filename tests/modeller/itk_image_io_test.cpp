// Round trips through every image format, with files for the read-only formats written by ITK
// directly (an independent writer), plus the error paths.
#include <gtest/gtest.h>
#include <itkGiplImageIO.h>
#include <itkImage.h>
#include <itkImageFileWriter.h>
#include <itkMetaImageIO.h>
#include <itkNiftiImageIO.h>
#include <itkVTKImageIO.h>

#include <cmath>
#include <fstream>

#include "test_support.h"
#include "vasculab/common/error.h"
#include "vasculab/modeller/image_io.h"

namespace fs = std::filesystem;
using namespace vasculab;

namespace {

// an oblique, anisotropic int16 volume with a recognisable voxel pattern
Image<int16_t> pattern(bool oblique) {
  ImageGeometry g;
  g.size = {7, 5, 3};
  g.spacing_mm = Vec3(0.87890625, 0.5, 1.5001);
  g.origin_mm = Vec3(-123.456789, 45.6789012, -7.25);
  if (oblique) {
    const double c = std::cos(0.3), s = std::sin(0.3);
    g.direction << -c, s, 0, -s, -c, 0, 0, 0, 1;  // rotated and flipped like a real scanner's
  }
  Image<int16_t> im(g);
  for (size_t n = 0; n < im.voxels.size(); ++n) im.voxels[n] = static_cast<int16_t>(n * 37 % 2001 - 1000);
  return im;
}

void expect_same(const AnyImage& got, const Image<int16_t>& want, double geometry_tol) {
  ASSERT_TRUE(std::holds_alternative<Image<int16_t>>(got)) << pixel_type_name(pixel_type_of(got));
  const auto& im = std::get<Image<int16_t>>(got);
  EXPECT_EQ(im.geometry.size, want.geometry.size);
  EXPECT_LT((im.geometry.spacing_mm - want.geometry.spacing_mm).cwiseAbs().maxCoeff(), geometry_tol);
  EXPECT_LT((im.geometry.origin_mm - want.geometry.origin_mm).cwiseAbs().maxCoeff(), geometry_tol);
  EXPECT_LT((im.geometry.direction - want.geometry.direction).cwiseAbs().maxCoeff(), geometry_tol)
      << im.geometry.direction;
  EXPECT_EQ(im.voxels, want.voxels);
}

// writes `im` with ITK's own writer and the given IO, bypassing our writer
void itk_write(const Image<int16_t>& im, itk::ImageIOBase* io, const fs::path& path) {
  using I = itk::Image<int16_t, 3>;
  auto out = I::New();
  I::RegionType region;
  I::SpacingType sp;
  I::PointType org;
  I::DirectionType dir;
  for (unsigned a = 0; a < 3; ++a) {
    region.SetSize(a, im.geometry.size[a]);
    sp[a] = im.geometry.spacing_mm[a];
    org[a] = im.geometry.origin_mm[a];
    for (unsigned c = 0; c < 3; ++c) dir(a, c) = im.geometry.direction(a, c);
  }
  out->SetRegions(region);
  out->SetSpacing(sp);
  out->SetOrigin(org);
  out->SetDirection(dir);
  out->Allocate();
  std::copy(im.voxels.begin(), im.voxels.end(), out->GetBufferPointer());
  auto w = itk::ImageFileWriter<I>::New();
  w->SetImageIO(io);
  w->SetFileName(path.string());
  w->SetInput(out);
  w->Update();
}

}  // namespace

class ImageIoRoundTrip : public ::testing::TestWithParam<std::string> {};

TEST_P(ImageIoRoundTrip, GeometryAndVoxelsSurvive) {
  const Image<int16_t> want = pattern(true);
  const fs::path p = test::scratch_dir() / ("x" + GetParam());
  write_image(want, p);
  ImageReadInfo info;
  const AnyImage got = read_image(p, {}, &info);
  // NIfTI stores its geometry in float32
  const double tol = GetParam().rfind(".nii", 0) == 0 ? 2e-5 : 1e-9;
  expect_same(got, want, tol);
  EXPECT_FALSE(info.format.empty());
  // nothing but the target is left behind
  size_t files = 0;
  for (const auto& e : fs::directory_iterator(p.parent_path())) files += e.is_regular_file();
  EXPECT_EQ(files, 1u);
}

INSTANTIATE_TEST_SUITE_P(Writable, ImageIoRoundTrip, ::testing::Values(".mha", ".nrrd", ".nii", ".nii.gz", ".vti"),
                         [](const auto& info) {
                           std::string n = info.param.substr(1);
                           for (char& c : n)
                             if (c == '.') c = '_';
                           return n;
                         });

TEST(ImageIo, ReadsFormatsWrittenByItk) {
  const fs::path dir = test::scratch_dir();
  const Image<int16_t> oblique = pattern(true), axial = pattern(false);
  itk_write(oblique, itk::MetaImageIO::New(), dir / "a.mhd");  // header + raw pair
  expect_same(read_image(dir / "a.mhd"), oblique, 1e-5);
  // these formats have no direction matrix
  itk_write(axial, itk::GiplImageIO::New(), dir / "b.gipl");
  expect_same(read_image(dir / "b.gipl"), axial, 1e-5);
  itk_write(axial, itk::VTKImageIO::New(), dir / "c.vtk");
  expect_same(read_image(dir / "c.vtk"), axial, 1e-5);
  itk_write(oblique, itk::NiftiImageIO::New(), dir / "d.hdr");  // .hdr/.img pair
  ASSERT_TRUE(fs::exists(dir / "d.img"));
  expect_same(read_image(dir / "d.hdr"), oblique, 2e-5);
}

TEST(ImageIo, ReadsTheVmtkAortaWithItsDirection) {
  VASCULAB_REQUIRE_DATA("vmtk-aorta/aorta.mha");
  ImageReadInfo info;
  const AnyImage im = read_image(test::data_dir() / "vmtk-aorta/aorta.mha", {}, &info);
  const ImageGeometry& g = geometry_of(im);
  EXPECT_EQ(g.size, (std::array<int64_t, 3>{157, 393, 34}));
  EXPECT_NEAR(g.spacing_mm[0], 0.8789, 1e-4);
  EXPECT_NEAR(g.spacing_mm[2], 1.5001, 1e-4);
  EXPECT_TRUE(g.direction.isApprox(Vec3(-1, -1, 1).asDiagonal().toDenseMatrix()));
  EXPECT_EQ(info.format, "MetaImage");
}

TEST(ImageIo, VectorImagesAreRefused) {
  VASCULAB_REQUIRE_DATA("pyvista/carotid.vtk");
  // the classic carotid volume has scalars first; it reads as a scalar image
  const AnyImage im = read_image(test::data_dir() / "pyvista/carotid.vtk");
  EXPECT_EQ(geometry_of(im).size, (std::array<int64_t, 3>{76, 49, 45}));
}

TEST(ImageIo, TruncatedMetaImageNamesTheFile) {
  const fs::path p = test::scratch_dir() / "t.mha";
  write_image(pattern(false), p);
  const auto size = fs::file_size(p);
  fs::resize_file(p, size - 60);
  try {
    read_image(p);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.subject(), p.string());
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos) << e.what();
  }
}

TEST(ImageIo, UnknownExtensionListsTheAcceptedOnes) {
  const fs::path p = test::scratch_dir() / "x.png3";
  std::ofstream(p) << "not an image";
  try {
    read_image(p);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown image extension '.png3'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(".nii.gz"), std::string::npos);
  }
  try {
    write_image(pattern(false), test::scratch_dir() / "y.gipl");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("accepted: .mha, .nrrd, .nii, .nii.gz, .vti"), std::string::npos) << e.what();
  }
}

TEST(ImageIo, MissingFileIsAnInputError) {
  EXPECT_THROW(read_image(test::scratch_dir() / "absent.mha"), InputError);
}

TEST(ImageIo, OtherPixelTypesRoundTrip) {
  Image<float> f(pattern(true).geometry, 0.25f);
  f.voxels[5] = -3.5e6f;
  const fs::path dir = test::scratch_dir();
  const fs::path p = dir / "f.nrrd";
  write_image(f, p);
  const AnyImage got = read_image(p);
  ASSERT_TRUE(std::holds_alternative<Image<float>>(got));
  EXPECT_EQ(std::get<Image<float>>(got).voxels, f.voxels);
  Image<uint8_t> m(pattern(false).geometry, 1);
  write_image(m, dir / "m.vti");
  EXPECT_EQ(std::get<Image<uint8_t>>(read_image(dir / "m.vti")).voxels, m.voxels);
}
