// DICOM reading: real series (JPEG 2000, reversed positions, gaps, multi-frame without geometry)
// and small synthetic series written here with ITK's GDCMImageIO (tilt, scrambled order, ...).
#include "vasculab/modeller/dicom.h"

#include <gtest/gtest.h>
#include <itkGDCMImageIO.h>
#include <itkImage.h>
#include <itkImageFileReader.h>
#include <itkImageFileWriter.h>
#include <itkMetaDataObject.h>
#include <itkImageRegionConstIteratorWithIndex.h>
#include <itkNiftiImageIO.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <optional>

#include "test_support.h"
#include "vasculab/common/error.h"
#include "vasculab/common/progress.h"

namespace fs = std::filesystem;
using namespace vasculab;
using vasculab::test::data_dir;
using vasculab::test::scratch_dir;

namespace {

fs::path data(const std::string& rel) { return data_dir() / rel; }

// the message of the InputError `fn` throws; fails the test when it throws nothing
template <class Fn>
std::string input_error(Fn&& fn) {
  try {
    fn();
  } catch (const InputError& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected an InputError";
  return {};
}

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

bool any_note_contains(const ImageReadInfo& info, const std::string& part) {
  for (const std::string& n : info.notes)
    if (contains(n, part)) return true;
  return false;
}

std::string all_notes(const ImageReadInfo& info) {
  std::string s;
  for (const std::string& n : info.notes) s += "  " + n + "\n";
  return s;
}

std::vector<Vec3> corner_points(const ImageGeometry& g) {
  std::vector<Vec3> out;
  for (int c = 0; c < 8; ++c) {
    const Vec3 ijk((c & 1) ? double(g.size[0] - 1) : 0.0, (c & 2) ? double(g.size[1] - 1) : 0.0,
                   (c & 4) ? double(g.size[2] - 1) : 0.0);
    out.push_back(g.index_to_physical(ijk));
  }
  return out;
}

// ---- synthetic DICOM (written with ITK's GDCMImageIO) -------------------------------------------

std::string ds_list(std::initializer_list<double> v) {
  std::string s;
  for (double x : v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.4f", x);
    s += (s.empty() ? "" : "\\") + std::string(buf);
  }
  return s;
}

struct SynthSlice {
  int columns = 8, rows = 8;
  Vec3 ipp = Vec3::Zero();
  double spacing = 1.0;
  int instance = 1;
  std::string series_uid = "1.2.826.0.1.3680043.9.7777.1";
  std::string description = "synthetic";
  std::optional<double> gantry_tilt;
  std::vector<int16_t> pixels;  // columns*rows, x fastest; zero when empty
};

void write_slice(const fs::path& file, const SynthSlice& s) {
  using Slice2 = itk::Image<int16_t, 2>;
  auto image = Slice2::New();
  Slice2::SizeType size;
  size[0] = static_cast<itk::SizeValueType>(s.columns);
  size[1] = static_cast<itk::SizeValueType>(s.rows);
  image->SetRegions(Slice2::RegionType(size));
  image->Allocate();
  std::vector<int16_t> px = s.pixels;
  px.resize(static_cast<size_t>(s.columns * s.rows), 0);
  std::copy(px.begin(), px.end(), image->GetBufferPointer());
  Slice2::SpacingType spacing;
  spacing.Fill(s.spacing);
  image->SetSpacing(spacing);

  itk::MetaDataDictionary& dict = image->GetMetaDataDictionary();
  const auto put = [&](const char* key, const std::string& value) {
    itk::EncapsulateMetaData<std::string>(dict, key, value);
  };
  put("0008|0016", "1.2.840.10008.5.1.4.1.1.2");  // CT Image Storage: IPP/IOP are written
  put("0008|0018", s.series_uid + "." + std::to_string(s.instance));
  put("0008|0060", "CT");
  put("0008|103e", s.description);
  put("0010|0010", "Synthetic^Patient");
  put("0020|000d", "1.2.826.0.1.3680043.9.7777");
  put("0020|000e", s.series_uid);
  put("0020|0013", std::to_string(s.instance));
  put("0020|0032", ds_list({s.ipp.x(), s.ipp.y(), s.ipp.z()}));
  put("0020|0037", "1\\0\\0\\0\\1\\0");
  if (s.gantry_tilt) put("0018|1120", ds_list({*s.gantry_tilt}));
  put("0028|0004", "MONOCHROME2");  // else GDCM warns while writing
  put("0028|1052", "0");
  put("0028|1053", "1");

  auto io = itk::GDCMImageIO::New();
  io->KeepOriginalUIDOn();
  auto writer = itk::ImageFileWriter<Slice2>::New();
  writer->SetImageIO(io);
  writer->SetInput(image);
  writer->SetFileName(file.string());
  writer->Update();
}

// ImagePositionPatient of a file, read with ITK's DICOM dictionary (independent of our scanner)
Vec3 file_ipp(const fs::path& file) {
  auto io = itk::GDCMImageIO::New();
  io->SetFileName(file.string());
  io->ReadImageInformation();
  std::string value;
  EXPECT_TRUE(itk::ExposeMetaData<std::string>(io->GetMetaDataDictionary(), "0020|0032", value)) << file;
  Vec3 p = Vec3::Zero();
  EXPECT_EQ(std::sscanf(value.c_str(), "%lf\\%lf\\%lf", &p[0], &p[1], &p[2]), 3) << value;
  return p;
}

}  // namespace

// ---- real data ---------------------------------------------------------------------------------

TEST(DicomTotalSeg, ReadsJpeg2000SeriesWithGeometry) {
  VASCULAB_REQUIRE_DATA("dicom/totalseg-ct-jpeg2000");
  ImageReadInfo info;
  const auto t0 = std::chrono::steady_clock::now();
  const AnyImage image = read_dicom(data("dicom/totalseg-ct-jpeg2000"), {}, &info);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("[ timing ] totalseg-ct-jpeg2000 (20 JPEG 2000 slices) read in %.3f s\n", seconds);
  RecordProperty("read_seconds", std::to_string(seconds));

  const ImageGeometry& g = geometry_of(image);
  EXPECT_EQ(g.size[0], 512);
  EXPECT_EQ(g.size[1], 512);
  EXPECT_EQ(g.size[2], 20);
  EXPECT_NEAR(g.spacing_mm[0], 0.9765625, 1e-6);
  EXPECT_NEAR(g.spacing_mm[1], 0.9765625, 1e-6);
  EXPECT_NEAR(g.spacing_mm[2], 2.0, 1e-4);
  EXPECT_TRUE(g.direction.isApprox(Mat3::Identity(), 1e-9));
  EXPECT_EQ(pixel_type_of(image), PixelType::Int16);
  const auto range = value_range(image);
  EXPECT_EQ(range[0], -1024.0);
  EXPECT_EQ(range[1], 1839.0);

  EXPECT_EQ(info.format, "DICOM series");
  EXPECT_TRUE(info.dicom);
  EXPECT_EQ(info.modality, "CT");
  EXPECT_EQ(info.series_uid, "");  // blanked inside the datasets
  EXPECT_EQ(info.series_description, "CT Body 3.0");
  EXPECT_EQ(info.file_count, 20u);
  EXPECT_NE(std::find(info.phi_tags.begin(), info.phi_tags.end(), "InstitutionAddress"), info.phi_tags.end());
  EXPECT_EQ(std::find(info.phi_tags.begin(), info.phi_tags.end(), "PatientName"), info.phi_tags.end());
}

TEST(DicomTotalSeg, GridMatchesTheSegmentationNifti) {
  VASCULAB_REQUIRE_DATA("dicom/totalseg-ct-jpeg2000");
  VASCULAB_REQUIRE_DATA("dicom/totalseg-ct-jpeg2000-seg.nii.gz");
  const AnyImage image = read_dicom(data("dicom/totalseg-ct-jpeg2000"));
  const ImageGeometry& g = geometry_of(image);

  // the label volume, read with ITK alone (LPS); it is stored y-flipped
  using LabelImage = itk::Image<float, 3>;
  auto reader = itk::ImageFileReader<LabelImage>::New();
  reader->SetImageIO(itk::NiftiImageIO::New());
  reader->SetFileName(data("dicom/totalseg-ct-jpeg2000-seg.nii.gz").string());
  reader->Update();
  const LabelImage* seg = reader->GetOutput();
  const auto size = seg->GetLargestPossibleRegion().GetSize();
  ASSERT_EQ(size[0], 512u);
  ASSERT_EQ(size[1], 512u);
  ASSERT_EQ(size[2], 20u);

  std::vector<Vec3> nifti_corners;
  for (int c = 0; c < 8; ++c) {
    LabelImage::IndexType idx;
    idx[0] = (c & 1) ? long(size[0] - 1) : 0;
    idx[1] = (c & 2) ? long(size[1] - 1) : 0;
    idx[2] = (c & 4) ? long(size[2] - 1) : 0;
    LabelImage::PointType p;
    seg->TransformIndexToPhysicalPoint(idx, p);
    nifti_corners.emplace_back(p[0], p[1], p[2]);
  }
  const std::vector<Vec3> dicom_corners = corner_points(g);
  for (const Vec3& p : nifti_corners) {
    double best = 1e9;
    for (const Vec3& q : dicom_corners) best = std::min(best, (p - q).norm());
    EXPECT_LT(best, 0.01) << "NIfTI corner " << p.transpose() << " has no DICOM corner";
  }

  // same physical content: the labelled voxels sit on tissue, not air, in the DICOM volume
  const auto& ct = std::get<Image<int16_t>>(image);
  size_t labelled = 0, on_tissue = 0;
  itk::ImageRegionConstIteratorWithIndex<LabelImage> it(seg, seg->GetLargestPossibleRegion());
  for (; !it.IsAtEnd(); ++it) {
    if (it.Get() <= 0.0f) continue;
    LabelImage::PointType p;
    seg->TransformIndexToPhysicalPoint(it.GetIndex(), p);
    const Vec3 ijk = g.physical_to_index(Vec3(p[0], p[1], p[2]));
    const int64_t i = std::lround(ijk[0]), j = std::lround(ijk[1]), k = std::lround(ijk[2]);
    ASSERT_TRUE(g.contains(i, j, k));
    ++labelled;
    if (ct.at(i, j, k) > -300) ++on_tissue;
  }
  ASSERT_GT(labelled, 1000u);
  std::printf("[ info   ] %zu labelled voxels, %.1f%% on tissue (HU > -300)\n", labelled,
              100.0 * double(on_tissue) / double(labelled));
  EXPECT_GT(double(on_tissue) / double(labelled), 0.95);
}

TEST(DicomPydicom, CT5NSortedByPositionNotInstance) {
  VASCULAB_REQUIRE_DATA("dicom/pydicom/CT5N");
  const fs::path folder = data("dicom/pydicom/CT5N");
  ImageReadInfo info;
  const AnyImage image = read_dicom(folder, {}, &info);
  const ImageGeometry& g = geometry_of(image);
  ASSERT_EQ(g.size[2], 5);
  EXPECT_GT(g.spacing_mm[2], 0.0);
  EXPECT_NEAR(g.spacing_mm[2], 2.5, 1e-4);
  EXPECT_TRUE(g.direction.col(2).isApprox(Vec3(0, 0, 1), 1e-9));

  // every file's IPP, independently: slice k of the volume must lie at the k-th lowest z
  std::vector<Vec3> ipps;
  for (const auto& e : fs::directory_iterator(folder)) ipps.push_back(file_ipp(e.path()));
  std::sort(ipps.begin(), ipps.end(), [](const Vec3& a, const Vec3& b) { return a.z() < b.z(); });
  ASSERT_EQ(ipps.size(), 5u);
  EXPECT_LT((g.origin_mm - ipps[0]).norm(), 1e-4);
  for (int k = 0; k < 5; ++k)
    EXPECT_LT((g.index_to_physical(Vec3(0, 0, k)) - ipps[static_cast<size_t>(k)]).norm(), 1e-3) << "slice " << k;
  EXPECT_EQ(info.file_count, 5u);
}

TEST(DicomPydicom, CT5NPixelsFollowTheSortedOrder) {
  VASCULAB_REQUIRE_DATA("dicom/pydicom/CT5N");
  // each slice of the volume must equal the file at that position, read alone
  const fs::path folder = data("dicom/pydicom/CT5N");
  const auto volume = std::get<Image<int16_t>>(read_dicom(folder));
  for (const auto& e : fs::directory_iterator(folder)) {
    const auto one = std::get<Image<int16_t>>(read_dicom(e.path()));
    const Vec3 ijk = volume.geometry.physical_to_index(one.geometry.origin_mm);
    const int64_t k = std::lround(ijk.z());
    ASSERT_TRUE(volume.geometry.contains(0, 0, k));
    const size_t n = static_cast<size_t>(volume.geometry.size[0] * volume.geometry.size[1]);
    EXPECT_TRUE(std::equal(one.voxels.begin(), one.voxels.end(), volume.voxels.begin() + static_cast<long>(k * n)))
        << e.path().filename() << " vs slice " << k;
  }
}

TEST(DicomPydicom, CT2GapIsRefusedThenResampled) {
  VASCULAB_REQUIRE_DATA("dicom/pydicom/CT2");
  const fs::path folder = data("dicom/pydicom/CT2");
  const std::string msg = input_error([&] { read_dicom(folder); });
  EXPECT_TRUE(contains(msg, "gap")) << msg;
  EXPECT_TRUE(contains(msg, "-99.48")) << msg;
  EXPECT_TRUE(contains(msg, "103.02")) << msg;
  EXPECT_TRUE(contains(msg, "1.25")) << msg;
  EXPECT_TRUE(contains(msg, "--resample-nonuniform")) << msg;

  ImageReadOptions options;
  options.resample_nonuniform = true;
  ImageReadInfo info;
  const AnyImage image = read_dicom(folder, options, &info);
  const ImageGeometry& g = geometry_of(image);
  EXPECT_EQ(g.size[2], 165);  // -99.48 ... 105.52 at 1.25 mm
  EXPECT_NEAR(g.spacing_mm[2], 1.25, 1e-3);
  EXPECT_NEAR(g.origin_mm.z(), -99.48, 1e-3);
  EXPECT_NEAR(g.index_to_physical(Vec3(0, 0, double(g.size[2] - 1))).z(), 105.52, 1e-3);
  EXPECT_TRUE(any_note_contains(info, "resampled")) << all_notes(info);

  // the last three output slices coincide with the last three input slices
  const auto ct = std::get<Image<int16_t>>(image);
  const auto last = std::get<Image<int16_t>>(read_dicom(folder / "17196"));
  const size_t n = static_cast<size_t>(g.size[0] * g.size[1]);
  EXPECT_TRUE(std::equal(last.voxels.begin(), last.voxels.end(), ct.voxels.begin() + long((g.size[2] - 1) * n)));
}

TEST(DicomPydicom, CTSmallSingleFileAndPhiNames) {
  VASCULAB_REQUIRE_DATA("dicom/pydicom/CT_small.dcm");
  ImageReadInfo info;
  const AnyImage image = read_dicom(data("dicom/pydicom/CT_small.dcm"), {}, &info);
  const ImageGeometry& g = geometry_of(image);
  EXPECT_EQ(g.size[0], 128);
  EXPECT_EQ(g.size[1], 128);
  EXPECT_EQ(g.size[2], 1);
  EXPECT_NEAR(g.spacing_mm[0], 0.661468, 1e-6);
  EXPECT_NEAR(g.spacing_mm[2], 5.0, 1e-6);  // SpacingBetweenSlices
  EXPECT_LT((g.origin_mm - Vec3(-158.135803, -179.035797, -75.699997)).norm(), 1e-4);
  EXPECT_EQ(info.format, "DICOM file");
  EXPECT_EQ(info.file_count, 1u);
  EXPECT_EQ(info.modality, "CT");

  for (const char* name : {"PatientName", "PatientID", "InstitutionName", "StudyID", "OtherPatientIDsSequence"})
    EXPECT_NE(std::find(info.phi_tags.begin(), info.phi_tags.end(), name), info.phi_tags.end()) << name;
  // empty in the file: not listed
  EXPECT_EQ(std::find(info.phi_tags.begin(), info.phi_tags.end(), "PatientBirthDate"), info.phi_tags.end());
  EXPECT_EQ(std::find(info.phi_tags.begin(), info.phi_tags.end(), "AccessionNumber"), info.phi_tags.end());
  // names only, never values
  std::string everything = info.series_description + info.series_uid;
  for (const auto& s : info.phi_tags) everything += s + "\n";
  for (const auto& s : info.notes) everything += s + "\n";
  for (const char* value : {"CompressedSamples", "1CT1", "JFK", "IMAGING CENTER"})
    EXPECT_FALSE(contains(everything, value)) << value;
}

TEST(DicomVmtk, MultiFrameWithoutGeometryReadsWithNotes) {
  VASCULAB_REQUIRE_DATA("dicom/vmtk-mr-multiframe.dcm");
  ImageReadInfo info;
  const AnyImage image = read_dicom(data("dicom/vmtk-mr-multiframe.dcm"), {}, &info);
  const ImageGeometry& g = geometry_of(image);
  EXPECT_EQ(g.size[0], 256);
  EXPECT_EQ(g.size[1], 256);
  EXPECT_EQ(g.size[2], 16);
  EXPECT_EQ(info.modality, "MR");
  EXPECT_TRUE(any_note_contains(info, "PixelSpacing")) << all_notes(info);
  EXPECT_TRUE(any_note_contains(info, "ImagePositionPatient")) << all_notes(info);
  EXPECT_TRUE(any_note_contains(info, "ImageOrientationPatient")) << all_notes(info);
  EXPECT_TRUE(any_note_contains(info, "slice spacing")) << all_notes(info);
  EXPECT_NEAR(g.spacing_mm[0], 1.0, 1e-12);
  EXPECT_NEAR(g.spacing_mm[2], 10.0, 1e-9);  // SliceThickness, as the note says
  const auto range = value_range(image);
  EXPECT_GE(range[0], 0.0);
  EXPECT_LE(range[1], 255.0);
  EXPECT_GT(range[1], 0.0);
}

TEST(DicomPydicom, IsDicomFile) {
  VASCULAB_REQUIRE_DATA("dicom/pydicom/CT_small.dcm");
  EXPECT_TRUE(is_dicom_file(data("dicom/pydicom/CT_small.dcm")));
  EXPECT_FALSE(is_dicom_file(data("dicom/totalseg-ct-jpeg2000-seg.nii.gz")));
  EXPECT_FALSE(is_dicom_file(data("dicom/pydicom/LICENSE")));
  EXPECT_FALSE(is_dicom_file(data("dicom/pydicom")));
}

TEST(DicomFolders, SeveralSeriesMustBeChosen) {
  VASCULAB_REQUIRE_DATA("dicom/pydicom/CT5N");
  VASCULAB_REQUIRE_DATA("dicom/pydicom/CT2");
  const fs::path dir = scratch_dir() / "mixed";
  fs::create_directories(dir);
  for (const char* sub : {"CT5N", "CT2"})
    for (const auto& e : fs::directory_iterator(data("dicom/pydicom") / sub))
      fs::create_symlink(e.path(), dir / (std::string(sub) + "_" + e.path().filename().string()));
  const std::string ct5n = "1.3.6.1.4.1.5962.1.1.0.0.0.1194734704.16302.0.6";
  const std::string ct2 = "1.3.6.1.4.1.5962.1.1.0.0.0.1196530851.28319.0.2";

  try {
    read_dicom(dir);
    ADD_FAILURE() << "expected an InputError";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(e.subject(), dir.string());
    EXPECT_TRUE(contains(msg, ct5n + "  \"SmartScore - Gated 0.5 sec\"  CT  5 slices")) << msg;
    EXPECT_TRUE(contains(msg, ct2 + "  \"Routine Brain\"  CT  4 slices")) << msg;
    EXPECT_TRUE(contains(msg, "--series UID")) << msg;
  }

  const auto series = list_dicom_series(dir);
  ASSERT_EQ(series.size(), 2u);
  EXPECT_EQ(series[0].slice_count + series[1].slice_count, 9u);

  ImageReadOptions options;
  options.series_uid = ct5n;
  ImageReadInfo info;
  const AnyImage image = read_dicom(dir, options, &info);
  EXPECT_EQ(geometry_of(image).size[2], 5);
  EXPECT_EQ(info.series_uid, ct5n);
  EXPECT_EQ(info.file_count, 5u);

  options.series_uid = "1.2.3.4";
  const std::string msg = input_error([&] { read_dicom(dir, options); });
  EXPECT_TRUE(contains(msg, "1.2.3.4") && contains(msg, ct5n) && contains(msg, ct2)) << msg;
}

TEST(DicomFolders, NoDicomFiles) {
  const auto expect_error = [](const std::function<void()>& fn, const std::string& part) {
    const std::string msg = input_error(fn);
    EXPECT_TRUE(contains(msg, part)) << msg;
  };
  const fs::path root = scratch_dir();  // (each call makes a fresh folder)
  const fs::path empty = root / "empty";
  fs::create_directories(empty);
  expect_error([&] { read_dicom(empty); }, "no DICOM files in folder");
  expect_error([&] { list_dicom_series(empty); }, "no DICOM files in folder");

  const fs::path junk = root / "junk";
  fs::create_directories(junk);
  std::ofstream(junk / "readme.txt") << "not an image\n";
  std::ofstream(junk / "data.bin", std::ios::binary) << std::string("\x08\x00\x05\x00garbage", 11);
  std::ofstream(junk / "empty.dcm");
  expect_error([&] { read_dicom(junk); }, "no DICOM files in folder");
  expect_error([&] { read_dicom(root / "absent"); }, "no such file or folder");
  expect_error([&] { read_dicom(junk / "readme.txt"); }, "not a DICOM file");
  expect_error([&] { read_dicom(junk / "data.bin"); }, "not a DICOM file");
}

TEST(DicomFolders, NonDicomFilesAreSkippedAndCounted) {
  VASCULAB_REQUIRE_DATA("dicom/pydicom/CT5N");
  const fs::path dir = scratch_dir() / "series";
  fs::create_directories(dir);
  for (const auto& e : fs::directory_iterator(data("dicom/pydicom/CT5N")))
    fs::create_symlink(e.path(), dir / e.path().filename());
  std::ofstream(dir / "notes.txt") << "hello\n";
  std::ofstream(dir / "Thumbs.db") << "xx";
  ImageReadInfo info;
  const AnyImage image = read_dicom(dir, {}, &info);
  EXPECT_EQ(geometry_of(image).size[2], 5);
  EXPECT_TRUE(any_note_contains(info, "skipped 2 files")) << all_notes(info);
}

// ---- synthetic series --------------------------------------------------------------------------

TEST(DicomSynthetic, SortsByPositionNotNameOrInstance) {
  const fs::path dir = scratch_dir();
  const int n = 6;
  const int instances[n] = {4, 1, 6, 2, 5, 3};
  for (int k = 0; k < n; ++k) {
    SynthSlice s;
    s.ipp = Vec3(-3.5, 2.0, 10.0 + 3.0 * k);
    s.instance = instances[k];
    s.pixels.assign(64, static_cast<int16_t>(100 + 10 * k));  // marker: slice k of the true order
    char name[32];
    std::snprintf(name, sizeof name, "IM%02d.dcm", n - 1 - k);  // names run against the position
    write_slice(dir / name, s);
  }
  ImageReadInfo info;
  const auto image = std::get<Image<int16_t>>(read_dicom(dir, {}, &info));
  ASSERT_EQ(image.geometry.size[2], n);
  EXPECT_NEAR(image.geometry.spacing_mm[2], 3.0, 1e-6);
  EXPECT_LT((image.geometry.origin_mm - Vec3(-3.5, 2.0, 10.0)).norm(), 1e-6);
  for (int k = 0; k < n; ++k) EXPECT_EQ(image.at(3, 4, k), 100 + 10 * k) << "slice " << k;
  EXPECT_EQ(info.phi_tags, std::vector<std::string>{"PatientName"});
}

TEST(DicomSynthetic, DuplicatePositionsAreRefused) {
  const fs::path dir = scratch_dir();
  for (int k = 0; k < 4; ++k) {
    SynthSlice s;
    s.ipp = Vec3(0, 0, k == 3 ? 2.0 : 1.0 * k);
    s.instance = k + 1;
    write_slice(dir / ("s" + std::to_string(k)), s);
  }
  ImageReadOptions options;
  options.resample_nonuniform = true;
  const std::string msg = input_error([&] { read_dicom(dir, options); });
  EXPECT_TRUE(contains(msg, "duplicate")) << msg;
}

TEST(DicomSynthetic, GantryTiltRefusedThenCorrected) {
  // 10 degrees: each slice's origin moves 1 mm in y per tan(10 deg)^-1 mm along z; a dot fixed in
  // space therefore moves one row up per slice in the input
  const fs::path dir = scratch_dir();
  const int n = 5, size = 16;
  const double dz = 1.0 / std::tan(10.0 * 3.14159265358979323846 / 180.0);
  for (int k = 0; k < n; ++k) {
    SynthSlice s;
    s.columns = s.rows = size;
    s.ipp = Vec3(0.0, 1.0 * k, dz * k);
    s.instance = k + 1;
    s.gantry_tilt = 10.0;
    s.pixels.assign(size * size, 0);
    s.pixels[static_cast<size_t>(8 + size * (10 - k))] = 1000;  // physical (8, 10, k dz)
    write_slice(dir / ("t" + std::to_string(k)), s);
  }
  const std::string msg = input_error([&] { read_dicom(dir); });
  EXPECT_TRUE(contains(msg, "tilt")) << msg;
  EXPECT_TRUE(contains(msg, "10.0 degrees")) << msg;
  EXPECT_TRUE(contains(msg, "--resample-nonuniform")) << msg;

  ImageReadOptions options;
  options.resample_nonuniform = true;
  ImageReadInfo info;
  const auto image = std::get<Image<int16_t>>(read_dicom(dir, options, &info));
  const ImageGeometry& g = image.geometry;
  ASSERT_EQ(g.size[2], n);
  EXPECT_TRUE(g.direction.isApprox(Mat3::Identity(), 1e-9));
  EXPECT_NEAR(g.spacing_mm[2], dz, 1e-3);
  EXPECT_TRUE(any_note_contains(info, "tilt")) << all_notes(info);
  for (int k = 0; k < n; ++k) {
    // the dot stays at one physical place, where the output geometry puts voxel (8, 10, k)
    const Vec3 dot(8.0, 10.0, dz * k);
    const Vec3 ijk = g.physical_to_index(dot);
    EXPECT_LT((ijk - Vec3(8, 10, k)).norm(), 1e-3);
    EXPECT_EQ(image.at(8, 10, k), 1000) << "slice " << k;
    int64_t bright = 0;
    for (int64_t j = 0; j < size; ++j)
      for (int64_t i = 0; i < size; ++i) bright += image.at(i, j, k) != 0;
    EXPECT_EQ(bright, 1) << "slice " << k;
  }
}

TEST(DicomSynthetic, HalfPixelTiltIsInterpolatedBilinearly) {
  const fs::path dir = scratch_dir();
  const int n = 3, size = 8;
  for (int k = 0; k < n; ++k) {
    SynthSlice s;
    s.ipp = Vec3(0.0, 0.5 * k, 2.0 * k);  // ~14 degrees
    s.instance = k + 1;
    s.pixels.assign(size * size, 0);
    for (int i = 0; i < size; ++i) s.pixels[static_cast<size_t>(i + size * 4)] = 1000;  // row j = 4
    write_slice(dir / ("h" + std::to_string(k)), s);
  }
  ImageReadOptions options;
  options.resample_nonuniform = true;
  const auto image = std::get<Image<int16_t>>(read_dicom(dir, options));
  // slice 1 is shifted by half a row: the bright row spreads over output rows 4 and 5
  EXPECT_EQ(image.at(3, 4, 0), 1000);
  EXPECT_EQ(image.at(3, 4, 1), 500);
  EXPECT_EQ(image.at(3, 5, 1), 500);
  EXPECT_EQ(image.at(3, 5, 2), 1000);
  EXPECT_EQ(image.at(3, 4, 2), 0);
}

TEST(DicomSynthetic, EnhancedMultiFrameUsesFunctionalGroups) {
  // ITK writes an Enhanced CT volume with the pixel spacing in the shared functional groups and
  // one position per frame in the per-frame groups; the top level has neither
  using Volume = itk::Image<int16_t, 3>;
  auto volume = Volume::New();
  Volume::SizeType size;
  size[0] = 8;
  size[1] = 6;
  size[2] = 4;
  volume->SetRegions(Volume::RegionType(size));
  volume->Allocate();
  for (int k = 0; k < 4; ++k) std::fill_n(volume->GetBufferPointer() + 48 * k, 48, static_cast<int16_t>(100 * k));
  Volume::SpacingType spacing;
  spacing[0] = 0.5;
  spacing[1] = 0.75;
  spacing[2] = 2.0;
  volume->SetSpacing(spacing);
  Volume::PointType origin;
  origin[0] = 1.0;
  origin[1] = 2.0;
  origin[2] = 3.0;
  volume->SetOrigin(origin);
  itk::MetaDataDictionary& dict = volume->GetMetaDataDictionary();
  itk::EncapsulateMetaData<std::string>(dict, "0008|0016", "1.2.840.10008.5.1.4.1.1.2.1");  // Enhanced CT
  itk::EncapsulateMetaData<std::string>(dict, "0008|0060", "CT");
  itk::EncapsulateMetaData<std::string>(dict, "0028|0004", "MONOCHROME2");
  const fs::path file = scratch_dir() / "enhanced.dcm";
  auto writer = itk::ImageFileWriter<Volume>::New();
  writer->SetImageIO(itk::GDCMImageIO::New());
  writer->SetInput(volume);
  writer->SetFileName(file.string());
  writer->Update();

  ImageReadInfo info;
  const auto image = std::get<Image<int16_t>>(read_dicom(file, {}, &info));
  const ImageGeometry& g = image.geometry;
  EXPECT_EQ(g.size[0], 8);
  EXPECT_EQ(g.size[1], 6);
  EXPECT_EQ(g.size[2], 4);
  EXPECT_NEAR(g.spacing_mm[0], 0.5, 1e-9);
  EXPECT_NEAR(g.spacing_mm[1], 0.75, 1e-9);
  EXPECT_NEAR(g.spacing_mm[2], 2.0, 1e-9);
  EXPECT_LT((g.origin_mm - Vec3(1, 2, 3)).norm(), 1e-9);
  for (int k = 0; k < 4; ++k) EXPECT_EQ(image.at(7, 5, k), 100 * k);
  EXPECT_FALSE(any_note_contains(info, "missing")) << all_notes(info);
}

TEST(DicomSynthetic, ReportsProgress) {
  const fs::path dir = scratch_dir();
  for (int k = 0; k < 3; ++k) {
    SynthSlice s;
    s.ipp = Vec3(0, 0, 1.5 * k);
    s.instance = k + 1;
    write_slice(dir / ("p" + std::to_string(k)), s);
  }
  std::FILE* stream = std::tmpfile();
  ASSERT_NE(stream, nullptr);
  {
    Progress progress(Progress::Style::Lines, stream);
    ImageReadOptions options;
    options.progress = &progress;
    read_dicom(dir, options);
  }
  std::rewind(stream);
  std::string out(4096, '\0');
  out.resize(std::fread(out.data(), 1, out.size(), stream));
  std::fclose(stream);
  EXPECT_TRUE(contains(out, "reading DICOM: 100%")) << out;
}
