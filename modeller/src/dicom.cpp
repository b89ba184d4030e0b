// DICOM files and series: scanning, sorting, checking and reading into our LPS volumes.
//
// Decisions:
// - scanning reads only a fixed set of header tags per file (gdcm::Reader::ReadSelectedTags), never
//   pixel data, so listing a 600-file folder is quick. Files that are not DICOM are skipped and
//   counted; DICOM files without an image (DICOMDIR, reports) likewise.
// - series are grouped by SeriesInstanceUID; files whose UID is empty form one series of their own
//   (some anonymisers blank the UIDs inside the datasets).
// - slices are sorted by their position along the slice normal, normal = row x column cosine of
//   ImageOrientationPatient, position = IPP . normal. The output direction columns are row, column
//   and normal; the origin is the IPP of the lowest slice; so the k spacing is always positive.
//   In messages "z" is that position along the normal.
// - spacing along i (the row direction) is PixelSpacing[1] (column spacing), along j PixelSpacing[0];
//   along k the mean distance between sorted positions, after checking that every gap is within
//   1% of the median gap. Duplicate positions are always refused (two acquisitions in one series).
// - gantry tilt is judged from the geometry: the slice origins must advance along the normal
//   (angle of IPP_last - IPP_first to the normal <= 0.5 deg). A nonzero GantryDetectorTilt whose
//   tilt is already in the orientation (origins along the normal) is a regular grid: noted only.
// - with resample_nonuniform, gaps and tilt are resampled onto a regular grid [row, col, normal]
//   at the median spacing: each output slice blends the two bracketing input slices linearly, each
//   shifted in-plane (bilinear) by its own origin offset; outside an input slice its minimum
//   value (air, background) is used. Input slices stream through a two-slice cache.
// - pixels come from ITK's GDCMImageIO per file (it decodes JPEG 2000 and the other compressed
//   syntaxes and applies rescale slope/intercept). Each file is read straight into its slot of the
//   preallocated output, through one slice of scratch when its type differs, so memory stays at the
//   volume plus a slice per thread (headers are read on one thread, since ITK sets a GDCM global
//   there; pixel data is then decoded on up to 8 threads).
// - output type: int16 when every file has slope 1 and an integral intercept and the values fit
//   (tried optimistically when the stored range does not prove it, re-read as float32 on the first
//   value that does not fit); float32 otherwise.
// - missing geometry tags are assumed (1 mm pixels, axial orientation, origin 0, slice spacing from
//   SpacingBetweenSlices, then SliceThickness, then 1 mm) and every assumption goes into the notes.
//   Multi-frame files also look in the shared and per-frame functional groups.
// - phi_tags lists the names of the patient-identifying tags that have a value in any file read
//   (names only, never values): the patient's names, IDs, birth date/time, age, address, phone
//   numbers, comments and history, the accession number, study ID and admission ID, the
//   institution's name, address and department, and the physicians' and operators' names. Dates of
//   the study and the patient's sex or weight are not listed: nearly every file has them.
#include "vasculab/modeller/dicom.h"

#include "vasculab/common/strings.h"

#include <gdcmDataSet.h>
#include <gdcmReader.h>
#include <gdcmSequenceOfItems.h>
#include <gdcmStringFilter.h>
#include <gdcmTag.h>
#include <gdcmTrace.h>
#include <itkGDCMImageIO.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <mutex>
#include <numeric>
#include <optional>
#include <set>
#include <sstream>
#include <thread>
#include <type_traits>

#include "vasculab/common/error.h"
#include "vasculab/common/progress.h"

namespace vasculab {
namespace fs = std::filesystem;

namespace {

// ---- tags --------------------------------------------------------------------------------------

const gdcm::Tag kMediaStorageSopClass(0x0002, 0x0002);
const gdcm::Tag kSopClass(0x0008, 0x0016);
const gdcm::Tag kModality(0x0008, 0x0060);
const gdcm::Tag kSeriesDescription(0x0008, 0x103e);
const gdcm::Tag kSliceThickness(0x0018, 0x0050);
const gdcm::Tag kSpacingBetweenSlices(0x0018, 0x0088);
const gdcm::Tag kGantryTilt(0x0018, 0x1120);
const gdcm::Tag kImagerPixelSpacing(0x0018, 0x1164);
const gdcm::Tag kSeriesUid(0x0020, 0x000e);
const gdcm::Tag kInstanceNumber(0x0020, 0x0013);
const gdcm::Tag kImagePosition(0x0020, 0x0032);
const gdcm::Tag kImageOrientation(0x0020, 0x0037);
const gdcm::Tag kPlanePosition(0x0020, 0x9113);
const gdcm::Tag kPlaneOrientation(0x0020, 0x9116);
const gdcm::Tag kSamplesPerPixel(0x0028, 0x0002);
const gdcm::Tag kNumberOfFrames(0x0028, 0x0008);
const gdcm::Tag kFrameIncrementPointer(0x0028, 0x0009);
const gdcm::Tag kRows(0x0028, 0x0010);
const gdcm::Tag kColumns(0x0028, 0x0011);
const gdcm::Tag kPixelSpacing(0x0028, 0x0030);
const gdcm::Tag kBitsAllocated(0x0028, 0x0100);
const gdcm::Tag kBitsStored(0x0028, 0x0101);
const gdcm::Tag kPixelRepresentation(0x0028, 0x0103);
const gdcm::Tag kRescaleIntercept(0x0028, 0x1052);
const gdcm::Tag kRescaleSlope(0x0028, 0x1053);
const gdcm::Tag kPixelMeasures(0x0028, 0x9110);
const gdcm::Tag kSharedGroups(0x5200, 0x9229);
const gdcm::Tag kPerFrameGroups(0x5200, 0x9230);
const gdcm::Tag kPixelData(0x7fe0, 0x0010);

constexpr double kPi = 3.14159265358979323846;
constexpr const char* kDicomDirSopClass = "1.2.840.10008.1.3.10";

struct PhiTag {
  uint16_t group, element;
  const char* name;
};
// patient-identifying tags whose presence (never value) is reported
constexpr PhiTag kPhiTags[] = {
    {0x0010, 0x0010, "PatientName"},
    {0x0010, 0x0020, "PatientID"},
    {0x0010, 0x0030, "PatientBirthDate"},
    {0x0010, 0x0032, "PatientBirthTime"},
    {0x0010, 0x1010, "PatientAge"},
    {0x0010, 0x1000, "OtherPatientIDs"},
    {0x0010, 0x1001, "OtherPatientNames"},
    {0x0010, 0x1002, "OtherPatientIDsSequence"},
    {0x0010, 0x1005, "PatientBirthName"},
    {0x0010, 0x1040, "PatientAddress"},
    {0x0010, 0x1060, "PatientMotherBirthName"},
    {0x0010, 0x1090, "MedicalRecordLocator"},
    {0x0010, 0x2154, "PatientTelephoneNumbers"},
    {0x0010, 0x21b0, "AdditionalPatientHistory"},
    {0x0010, 0x4000, "PatientComments"},
    {0x0008, 0x0050, "AccessionNumber"},
    {0x0020, 0x0010, "StudyID"},
    {0x0038, 0x0010, "AdmissionID"},
    {0x0008, 0x0080, "InstitutionName"},
    {0x0008, 0x0081, "InstitutionAddress"},
    {0x0008, 0x1040, "InstitutionalDepartmentName"},
    {0x0008, 0x0090, "ReferringPhysicianName"},
    {0x0008, 0x0092, "ReferringPhysicianAddress"},
    {0x0008, 0x0094, "ReferringPhysicianTelephoneNumbers"},
    {0x0008, 0x1048, "PhysiciansOfRecord"},
    {0x0008, 0x1050, "PerformingPhysicianName"},
    {0x0008, 0x1060, "NameOfPhysiciansReadingStudy"},
    {0x0008, 0x1070, "OperatorsName"},
    {0x0032, 0x1032, "RequestingPhysician"},
};

const std::set<gdcm::Tag>& scan_tags() {
  static const std::set<gdcm::Tag> tags = [] {
    std::set<gdcm::Tag> t = {kSopClass,         kModality,          kSeriesDescription,   kSliceThickness,
                             kSpacingBetweenSlices, kGantryTilt,     kImagerPixelSpacing,  kSeriesUid,
                             kInstanceNumber,   kImagePosition,     kImageOrientation,    kSamplesPerPixel,
                             kNumberOfFrames,   kFrameIncrementPointer, kRows,            kColumns,
                             kPixelSpacing,     kBitsAllocated,     kBitsStored,          kPixelRepresentation,
                             kRescaleIntercept, kRescaleSlope,      kSharedGroups,        kPerFrameGroups};
    for (const PhiTag& p : kPhiTags) t.insert(gdcm::Tag(p.group, p.element));
    return t;
  }();
  return tags;
}

// ---- small helpers -----------------------------------------------------------------------------

std::string trim(std::string s) {
  const auto junk = [](char c) { return c == ' ' || c == '\0' || c == '\t' || c == '\r' || c == '\n'; };
  while (!s.empty() && junk(s.back())) s.pop_back();
  size_t b = 0;
  while (b < s.size() && junk(s[b])) ++b;
  return s.substr(b);
}

std::string fmt(double v, int decimals = 2) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

// shortest readable form of a number: "1", "0.977", "2.5"
std::string num(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

double median_of(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  const double hi = v[mid];
  if (v.size() % 2) return hi;
  const double lo = *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid));
  return 0.5 * (lo + hi);
}

bool has_dicm_preamble(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  char buf[132];
  if (!in.read(buf, sizeof buf)) return false;
  return std::string(buf + 128, 4) == "DICM";
}

// a file without the preamble must start with a plausible little-endian element of group 2 or 8
// whose length fits the file (guards GDCM against allocating a garbage length)
bool starts_like_raw_dicom(const fs::path& file) {
  std::error_code ec;
  const uintmax_t file_size = fs::file_size(file, ec);
  std::ifstream in(file, std::ios::binary);
  unsigned char b[12];
  if (ec || !in.read(reinterpret_cast<char*>(b), sizeof b)) return false;
  const unsigned group = b[0] | (b[1] << 8);
  if (group != 0x0002 && group != 0x0008) return false;
  const std::string vr(reinterpret_cast<const char*>(b + 4), 2);
  static const std::set<std::string> long_vrs = {"OB", "OD", "OF", "OL", "OW", "SQ", "UC", "UN", "UR", "UT"};
  static const std::set<std::string> short_vrs = {"AE", "AS", "AT", "CS", "DA", "DS", "DT", "FD", "FL", "IS",
                                                  "LO", "LT", "PN", "SH", "SL", "SS", "ST", "TM", "UI", "UL", "US"};
  uint64_t length;
  if (short_vrs.count(vr))
    length = b[6] | (b[7] << 8);
  else if (long_vrs.count(vr))
    length = uint64_t(b[8]) | (uint64_t(b[9]) << 8) | (uint64_t(b[10]) << 16) | (uint64_t(b[11]) << 24);
  else  // implicit VR
    length = uint64_t(b[4]) | (uint64_t(b[5]) << 8) | (uint64_t(b[6]) << 16) | (uint64_t(b[7]) << 24);
  return length == 0xffffffffu || length + 8 <= file_size;
}

// GDCM reports oddities (unknown private tags, defaults taken) on stderr; we report through notes
// and errors instead, so it is muted while we call it
class QuietGdcm {
 public:
  QuietGdcm() : warning_(gdcm::Trace::GetWarningFlag()), error_(gdcm::Trace::GetErrorFlag()) {
    gdcm::Trace::WarningOff();
    gdcm::Trace::ErrorOff();
  }
  ~QuietGdcm() {
    gdcm::Trace::SetWarning(warning_);
    gdcm::Trace::SetError(error_);
  }
  QuietGdcm(const QuietGdcm&) = delete;
  QuietGdcm& operator=(const QuietGdcm&) = delete;

 private:
  bool warning_, error_;
};

bool has_group8(const gdcm::DataSet& ds) {
  for (auto it = ds.Begin(); it != ds.End(); ++it)
    if (it->GetTag().GetGroup() == 0x0008) return true;
  return false;
}

// tag values as text, for any VR (binary US included), top-level or nested
class TagText {
 public:
  explicit TagText(const gdcm::File& file) { filter_.SetFile(file); }

  std::string str(const gdcm::DataSet& ds, const gdcm::Tag& tag) const {
    if (!ds.FindDataElement(tag)) return {};
    const gdcm::DataElement& de = ds.GetDataElement(tag);
    if (de.IsEmpty()) return {};
    return trim(filter_.ToString(de));
  }
  // the backslash-separated numbers of a DS/IS/US/FD value; empty when absent or unparsable
  std::vector<double> nums(const gdcm::DataSet& ds, const gdcm::Tag& tag) const {
    std::vector<double> out;
    std::stringstream ss(str(ds, tag));
    std::string part;
    while (std::getline(ss, part, '\\')) {
      part = trim(part);
      char* end = nullptr;
      const double v = std::strtod(part.c_str(), &end);
      if (part.empty() || end == part.c_str() || !std::isfinite(v)) return {};
      out.push_back(v);
    }
    return out;
  }
  std::optional<double> one(const gdcm::DataSet& ds, const gdcm::Tag& tag) const {
    const std::vector<double> v = nums(ds, tag);
    if (v.empty()) return std::nullopt;
    return v[0];
  }

 private:
  gdcm::StringFilter filter_;
};

gdcm::SmartPointer<gdcm::SequenceOfItems> sequence(const gdcm::DataSet& ds, const gdcm::Tag& tag) {
  if (!ds.FindDataElement(tag)) return nullptr;
  const gdcm::DataElement& de = ds.GetDataElement(tag);
  if (de.IsEmpty()) return nullptr;
  return de.GetValueAsSQ();
}

bool element_has_value(const gdcm::DataSet& ds, const gdcm::Tag& tag) {
  if (!ds.FindDataElement(tag)) return false;
  const gdcm::DataElement& de = ds.GetDataElement(tag);
  if (de.IsEmpty()) return false;
  if (const gdcm::ByteValue* bv = de.GetByteValue()) {
    if (de.GetVR() == gdcm::VR::SQ) return bv->GetLength() > 0;
    return !trim(std::string(bv->GetPointer(), bv->GetLength())).empty();
  }
  const gdcm::SmartPointer<gdcm::SequenceOfItems> sq = de.GetValueAsSQ();
  return sq && sq->GetNumberOfItems() > 0;
}

// ---- scanning ----------------------------------------------------------------------------------

// what one file's header says
struct FileInfo {
  fs::path path;
  std::string series_uid, description, modality;
  int64_t rows = 0, columns = 0, frames = 1;
  int samples = 1, bits_allocated = 0, bits_stored = 0, pixel_representation = 0;
  double slope = 1.0, intercept = 0.0;
  std::vector<double> orientation;    // 6 cosines, or empty
  std::vector<double> position;       // 3 mm, or empty
  std::vector<double> pixel_spacing;  // [row spacing, column spacing], or empty
  bool imager_pixel_spacing = false;  // pixel_spacing came from ImagerPixelSpacing
  std::optional<double> spacing_between, slice_thickness, gantry_tilt;
  std::optional<long> instance;
  std::vector<std::vector<double>> frame_positions;  // multi-frame: per-frame IPP (may be empty)
  bool frames_are_time = false;                      // FrameIncrementPointer names a time tag
  std::vector<std::string> phi;
};

enum class ScanOutcome { NotDicom, NoImage, Image };

// the nested data set of item 1 of `tag`'s sequence inside `ds`, or nullptr
struct Item1 {
  gdcm::SmartPointer<gdcm::SequenceOfItems> sq;
  const gdcm::DataSet* get() const {
    if (!sq || sq->GetNumberOfItems() < 1) return nullptr;
    return &sq->GetItem(1).GetNestedDataSet();
  }
};
Item1 item1(const gdcm::DataSet* ds, const gdcm::Tag& tag) {
  if (!ds) return {};
  return Item1{sequence(*ds, tag)};
}

// reads the functional groups of an enhanced / multi-frame file for what the top level lacks
void scan_functional_groups(const gdcm::DataSet& ds, const TagText& tt, FileInfo& f) {
  const Item1 shared = item1(&ds, kSharedGroups);
  const gdcm::SmartPointer<gdcm::SequenceOfItems> per_frame = sequence(ds, kPerFrameGroups);
  const gdcm::DataSet* first_frame =
      per_frame && per_frame->GetNumberOfItems() > 0 ? &per_frame->GetItem(1).GetNestedDataSet() : nullptr;

  // macro `seq` in the shared groups, else in the first frame's groups
  const auto find = [&](const gdcm::Tag& seq, const gdcm::Tag& tag) -> std::vector<double> {
    for (const gdcm::DataSet* groups : {shared.get(), first_frame}) {
      const Item1 macro = item1(groups, seq);
      if (const gdcm::DataSet* m = macro.get()) {
        std::vector<double> v = tt.nums(*m, tag);
        if (!v.empty()) return v;
      }
    }
    return {};
  };
  if (f.pixel_spacing.size() != 2) {
    f.pixel_spacing = find(kPixelMeasures, kPixelSpacing);
    if (f.pixel_spacing.size() != 2) f.pixel_spacing.clear();
  }
  if (!f.slice_thickness) {
    const std::vector<double> v = find(kPixelMeasures, kSliceThickness);
    if (!v.empty()) f.slice_thickness = v[0];
  }
  if (!f.spacing_between) {
    const std::vector<double> v = find(kPixelMeasures, kSpacingBetweenSlices);
    if (!v.empty()) f.spacing_between = v[0];
  }
  if (f.orientation.size() != 6) {
    f.orientation = find(kPlaneOrientation, kImageOrientation);
    if (f.orientation.size() != 6) f.orientation.clear();
  }
  if (per_frame && static_cast<int64_t>(per_frame->GetNumberOfItems()) == f.frames) {
    for (gdcm::SequenceOfItems::SizeType i = 1; i <= per_frame->GetNumberOfItems(); ++i) {
      const Item1 pos = item1(&per_frame->GetItem(i).GetNestedDataSet(), kPlanePosition);
      std::vector<double> p = pos.get() ? tt.nums(*pos.get(), kImagePosition) : std::vector<double>{};
      if (p.size() != 3) {
        f.frame_positions.clear();
        break;
      }
      f.frame_positions.push_back(p);
    }
  }
  if (f.position.empty() && !f.frame_positions.empty()) f.position = f.frame_positions.front();
}

ScanOutcome scan_file(const fs::path& path, FileInfo* out) {
  const bool preamble = has_dicm_preamble(path);
  if (!preamble && !starts_like_raw_dicom(path)) return ScanOutcome::NotDicom;
  gdcm::Reader reader;
  reader.SetFileName(path.string().c_str());
  if (!reader.ReadSelectedTags(scan_tags())) return ScanOutcome::NotDicom;
  const gdcm::File& file = reader.GetFile();
  const gdcm::DataSet& ds = file.GetDataSet();
  if (!preamble && !has_group8(ds)) return ScanOutcome::NotDicom;

  const TagText tt(file);
  std::string sop_class = tt.str(ds, kSopClass);
  if (sop_class.empty()) sop_class = tt.str(file.GetHeader(), kMediaStorageSopClass);
  if (sop_class == kDicomDirSopClass) return ScanOutcome::NoImage;

  FileInfo f;
  f.path = path;
  f.rows = static_cast<int64_t>(tt.one(ds, kRows).value_or(0));
  f.columns = static_cast<int64_t>(tt.one(ds, kColumns).value_or(0));
  if (f.rows <= 0 || f.columns <= 0) return ScanOutcome::NoImage;
  f.frames = std::max<int64_t>(1, static_cast<int64_t>(tt.one(ds, kNumberOfFrames).value_or(1)));
  f.samples = static_cast<int>(tt.one(ds, kSamplesPerPixel).value_or(1));
  f.bits_allocated = static_cast<int>(tt.one(ds, kBitsAllocated).value_or(0));
  f.bits_stored = static_cast<int>(tt.one(ds, kBitsStored).value_or(f.bits_allocated));
  f.pixel_representation = static_cast<int>(tt.one(ds, kPixelRepresentation).value_or(0));
  f.slope = tt.one(ds, kRescaleSlope).value_or(1.0);
  f.intercept = tt.one(ds, kRescaleIntercept).value_or(0.0);
  if (f.slope == 0.0) f.slope = 1.0;  // a zero slope is a broken tag; GDCM ignores it too

  f.series_uid = tt.str(ds, kSeriesUid);
  f.description = tt.str(ds, kSeriesDescription);
  f.modality = tt.str(ds, kModality);
  if (const std::optional<double> n = tt.one(ds, kInstanceNumber)) f.instance = std::lround(*n);

  f.orientation = tt.nums(ds, kImageOrientation);
  if (f.orientation.size() != 6) f.orientation.clear();
  f.position = tt.nums(ds, kImagePosition);
  if (f.position.size() != 3) f.position.clear();
  f.pixel_spacing = tt.nums(ds, kPixelSpacing);
  if (f.pixel_spacing.size() != 2) f.pixel_spacing.clear();
  f.spacing_between = tt.one(ds, kSpacingBetweenSlices);
  f.slice_thickness = tt.one(ds, kSliceThickness);
  f.gantry_tilt = tt.one(ds, kGantryTilt);
  scan_functional_groups(ds, tt, f);
  if (f.pixel_spacing.empty()) {
    f.pixel_spacing = tt.nums(ds, kImagerPixelSpacing);
    if (f.pixel_spacing.size() == 2) f.imager_pixel_spacing = true;
    else f.pixel_spacing.clear();
  }
  for (const double s : f.pixel_spacing)
    if (!(s > 0.0)) f.pixel_spacing.clear();
  if (f.spacing_between && !(*f.spacing_between > 0.0)) f.spacing_between.reset();
  if (f.slice_thickness && !(*f.slice_thickness > 0.0)) f.slice_thickness.reset();

  // frame increment pointer (AT, little endian): frames indexed by time are a cine, not slices
  if (ds.FindDataElement(kFrameIncrementPointer)) {
    if (const gdcm::ByteValue* bv = ds.GetDataElement(kFrameIncrementPointer).GetByteValue()) {
      const auto* b = reinterpret_cast<const unsigned char*>(bv->GetPointer());
      for (uint32_t i = 0; i + 4 <= bv->GetLength(); i += 4) {
        const unsigned group = b[i] | (b[i + 1] << 8), element = b[i + 2] | (b[i + 3] << 8);
        if (group == 0x0018 && (element == 0x1063 || element == 0x1065)) f.frames_are_time = true;
      }
    }
  }
  for (const PhiTag& p : kPhiTags)
    if (element_has_value(ds, gdcm::Tag(p.group, p.element))) f.phi.push_back(p.name);
  if (out) *out = std::move(f);
  return ScanOutcome::Image;
}

struct FolderScan {
  std::vector<FileInfo> images;
  size_t not_dicom = 0;  // files skipped: not DICOM
  size_t no_image = 0;   // DICOM files without an image (DICOMDIR, reports, ...)
};

template <class OnFile>
FolderScan scan_folder(const fs::path& folder, OnFile&& on_file) {
  std::vector<fs::path> paths;
  std::error_code ec;
  for (fs::directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec)) {
    std::error_code ec2;
    if (it->is_regular_file(ec2)) paths.push_back(it->path());
  }
  if (ec) throw RuntimeError(folder.string() + ": cannot list the folder: " + ec.message());
  std::sort(paths.begin(), paths.end());
  FolderScan scan;
  for (size_t i = 0; i < paths.size(); ++i) {
    FileInfo f;
    switch (scan_file(paths[i], &f)) {
      case ScanOutcome::NotDicom: ++scan.not_dicom; break;
      case ScanOutcome::NoImage: ++scan.no_image; break;
      case ScanOutcome::Image: scan.images.push_back(std::move(f)); break;
    }
    on_file(i + 1, paths.size());
  }
  if (scan.images.empty()) {
    if (scan.no_image > 0)
      throw InputError(folder.string(), "no DICOM image files in folder (" + std::to_string(scan.no_image) +
                                            " DICOM files without pixel data, such as DICOMDIR)");
    throw InputError(folder.string(), "no DICOM files in folder");
  }
  return scan;
}

// series in order of first appearance; each holds indices into `images`
std::vector<std::pair<std::string, std::vector<size_t>>> group_series(const std::vector<FileInfo>& images) {
  std::vector<std::pair<std::string, std::vector<size_t>>> groups;
  std::map<std::string, size_t> index;
  for (size_t i = 0; i < images.size(); ++i) {
    auto [it, fresh] = index.emplace(images[i].series_uid, groups.size());
    if (fresh) groups.push_back({images[i].series_uid, {}});
    groups[it->second].second.push_back(i);
  }
  return groups;
}

std::string series_line(const DicomSeriesSummary& s) {
  std::string line = "  " + (s.uid.empty() ? std::string("(no SeriesInstanceUID)") : s.uid);
  line += "  \"" + s.description + "\"";
  if (!s.modality.empty()) line += "  " + s.modality;
  line += "  " + std::to_string(s.slice_count) + (s.slice_count == 1 ? " slice" : " slices");
  return line;
}

std::vector<DicomSeriesSummary> summarise(const FolderScan& scan) {
  std::vector<DicomSeriesSummary> out;
  for (const auto& [uid, members] : group_series(scan.images)) {
    DicomSeriesSummary s;
    s.uid = uid;
    s.description = scan.images[members[0]].description;
    s.modality = scan.images[members[0]].modality;
    s.slice_count = members.size();
    for (const size_t m : members) s.files.push_back(scan.images[m].path);
    out.push_back(std::move(s));
  }
  return out;
}

// ---- geometry ----------------------------------------------------------------------------------

struct Slice {
  size_t file = 0;    // index into the series' files
  int64_t frame = 0;  // frame within that file
  Vec3 ipp = Vec3::Zero();
  double pos = 0.0;   // ipp . normal
  std::optional<long> instance;
  Eigen::Vector2d shift_px = Eigen::Vector2d::Zero();  // in-plane origin offset (resampling), pixels
};

Slice make_slice(size_t file, int64_t frame, const Vec3& ipp) {
  Slice s;
  s.file = file;
  s.frame = frame;
  s.ipp = ipp;
  return s;
}

// the sorted, checked slice stack of one series and the grid it maps onto
struct Stack {
  int64_t columns = 0, rows = 0;
  Vec3 row{1, 0, 0}, col{0, 1, 0}, normal{0, 0, 1};
  double spacing_i = 1.0, spacing_j = 1.0, spacing_k = 1.0;
  std::vector<Slice> slices;  // sorted along the normal
  bool multiframe = false;    // one file holding all slices as frames
  bool resample = false;      // output grid differs from the input slices
  int64_t out_slices = 0;     // slices of the output grid

  ImageGeometry geometry() const {
    ImageGeometry g;
    g.size = {columns, rows, out_slices};
    g.spacing_mm = Vec3(spacing_i, spacing_j, spacing_k);
    g.origin_mm = slices.front().ipp;
    g.direction.col(0) = row;
    g.direction.col(1) = col;
    g.direction.col(2) = normal;
    return g;
  }
};

std::string slice_label_pair(const Stack& st, const std::vector<FileInfo>& files, size_t a, size_t b) {
  const Slice& sa = st.slices[a];
  const Slice& sb = st.slices[b];
  if (st.multiframe) return "frames " + std::to_string(sa.frame + 1) + " and " + std::to_string(sb.frame + 1);
  if (sa.instance && sb.instance)
    return "instances " + std::to_string(*sa.instance) + " and " + std::to_string(*sb.instance);
  return "files " + files[sa.file].path.filename().string() + " and " + files[sb.file].path.filename().string();
}

// slice spacing when positions cannot tell: SpacingBetweenSlices, SliceThickness, 1 mm
double assumed_slice_spacing(const FileInfo& f, const std::string& why, std::vector<std::string>& notes) {
  if (f.spacing_between) return *f.spacing_between;
  if (f.slice_thickness) {
    notes.push_back(why + ": assumed the SliceThickness (0018,0050), " + num(*f.slice_thickness) + " mm");
    return *f.slice_thickness;
  }
  notes.push_back(why + ": assumed 1 mm");
  return 1.0;
}

Stack build_stack(const std::vector<FileInfo>& files, const std::string& subject, const ImageReadOptions& options,
                  std::vector<std::string>& notes) {
  VASCULAB_DEMAND(!files.empty(), "a series has files");
  const FileInfo& first = files.front();
  Stack st;
  st.rows = first.rows;
  st.columns = first.columns;
  st.multiframe = files.size() == 1 && first.frames > 1;

  // sizes, pixel layout
  for (const FileInfo& f : files) {
    if (f.samples != 1)
      throw InputError(subject, "colour or multi-sample pixels (SamplesPerPixel " + std::to_string(f.samples) +
                                    " in " + f.path.filename().string() + "); only scalar images are read");
    if (f.rows != st.rows || f.columns != st.columns)
      throw InputError(subject, "mixed image sizes in one series: " + first.path.filename().string() + " is " +
                                    std::to_string(st.columns) + "x" + std::to_string(st.rows) + ", " +
                                    f.path.filename().string() + " is " + std::to_string(f.columns) + "x" +
                                    std::to_string(f.rows));
    if (files.size() > 1 && f.frames > 1)
      throw InputError(subject, "series of multi-frame files (" + f.path.filename().string() + " has " +
                                    std::to_string(f.frames) + " frames); read one file at a time");
  }

  // orientation: the same in every file, or missing in all
  const auto count_with = [&](auto has) {
    return static_cast<size_t>(std::count_if(files.begin(), files.end(), has));
  };
  const size_t with_iop = count_with([](const FileInfo& f) { return !f.orientation.empty(); });
  if (with_iop == 0) {
    notes.push_back("missing ImageOrientationPatient (0020,0037): assumed axial, rows along +x (L) and "
                    "columns along +y (P)");
  } else if (with_iop < files.size()) {
    throw InputError(subject, "ImageOrientationPatient (0020,0037) is missing in " +
                                  std::to_string(files.size() - with_iop) + " of " + std::to_string(files.size()) +
                                  " files");
  } else {
    for (const FileInfo& f : files)
      for (int c = 0; c < 6; ++c)
        if (std::abs(f.orientation[static_cast<size_t>(c)] - first.orientation[static_cast<size_t>(c)]) > 1e-3)
          throw InputError(subject, "mixed orientations in one series: " + first.path.filename().string() +
                                        " and " + f.path.filename().string() +
                                        " differ in ImageOrientationPatient (0020,0037)");
    const std::vector<double>& o = first.orientation;
    st.row = Vec3(o[0], o[1], o[2]);
    st.col = Vec3(o[3], o[4], o[5]);
    if (st.row.norm() < 1e-6 || st.col.norm() < 1e-6 || st.row.cross(st.col).norm() < 1e-3)
      throw InputError(subject, "ImageOrientationPatient (0020,0037) does not give two independent directions");
    st.row.normalize();
    st.col.normalize();
  }
  st.normal = st.row.cross(st.col).normalized();

  // pixel spacing: [row spacing (along the column direction), column spacing (along the row direction)]
  const size_t with_ps = count_with([](const FileInfo& f) { return !f.pixel_spacing.empty(); });
  if (with_ps == 0) {
    notes.push_back("missing PixelSpacing (0028,0030): assumed 1 mm");
  } else if (with_ps < files.size()) {
    throw InputError(subject, "PixelSpacing (0028,0030) is missing in " + std::to_string(files.size() - with_ps) +
                                  " of " + std::to_string(files.size()) + " files");
  } else {
    for (const FileInfo& f : files)
      if (std::abs(f.pixel_spacing[0] - first.pixel_spacing[0]) > 1e-3 ||
          std::abs(f.pixel_spacing[1] - first.pixel_spacing[1]) > 1e-3)
        throw InputError(subject, "mixed pixel spacing in one series: " + first.path.filename().string() + " and " +
                                      f.path.filename().string());
    st.spacing_i = first.pixel_spacing[1];
    st.spacing_j = first.pixel_spacing[0];
    if (first.imager_pixel_spacing)
      notes.push_back("missing PixelSpacing (0028,0030): used ImagerPixelSpacing (0018,1164), " +
                      num(st.spacing_j) + " x " + num(st.spacing_i) + " mm at the detector");
  }

  // slices and their positions
  if (st.multiframe) {
    if (static_cast<int64_t>(first.frame_positions.size()) == first.frames) {
      for (int64_t fr = 0; fr < first.frames; ++fr) {
        const std::vector<double>& p = first.frame_positions[static_cast<size_t>(fr)];
        st.slices.push_back(make_slice(0, fr, Vec3(p[0], p[1], p[2])));
      }
    } else {
      const double dz = assumed_slice_spacing(
          first, "missing slice spacing (no per-frame positions or SpacingBetweenSlices (0018,0088))", notes);
      Vec3 origin = Vec3::Zero();
      if (first.position.empty())
        notes.push_back("missing ImagePositionPatient (0020,0032): assumed origin (0, 0, 0), frames stacked "
                        "along the slice normal in file order");
      else
        origin = Vec3(first.position[0], first.position[1], first.position[2]);
      for (int64_t fr = 0; fr < first.frames; ++fr)
        st.slices.push_back(make_slice(0, fr, origin + static_cast<double>(fr) * dz * st.normal));
    }
    if (first.frames_are_time)
      notes.push_back("FrameIncrementPointer (0028,0009) points at a frame time: the " +
                      std::to_string(first.frames) + " frames are probably time points, read as slices");
  } else {
    const size_t with_ipp = count_with([](const FileInfo& f) { return !f.position.empty(); });
    if (with_ipp > 0 && with_ipp < files.size())
      throw InputError(subject, "ImagePositionPatient (0020,0032) is missing in " +
                                    std::to_string(files.size() - with_ipp) + " of " +
                                    std::to_string(files.size()) + " files");
    for (size_t i = 0; i < files.size(); ++i) {
      Slice s = make_slice(i, 0, Vec3::Zero());
      s.instance = files[i].instance;
      if (with_ipp) s.ipp = Vec3(files[i].position[0], files[i].position[1], files[i].position[2]);
      st.slices.push_back(s);
    }
    if (with_ipp == 0) {
      // no positions: order by instance number, then file name, and stack at the assumed spacing
      std::stable_sort(st.slices.begin(), st.slices.end(), [](const Slice& a, const Slice& b) {
        return a.instance.value_or(std::numeric_limits<long>::max()) <
               b.instance.value_or(std::numeric_limits<long>::max());
      });
      const double dz = files.size() > 1 ? assumed_slice_spacing(first, "missing slice spacing (no slice positions)",
                                                                 notes)
                                         : 1.0;
      for (size_t k = 0; k < st.slices.size(); ++k) st.slices[k].ipp = static_cast<double>(k) * dz * st.normal;
      notes.push_back(std::string("missing ImagePositionPatient (0020,0032): assumed origin (0, 0, 0)") +
                      (files.size() > 1 ? ", slices ordered by InstanceNumber" : ""));
    }
  }
  for (Slice& s : st.slices) s.pos = s.ipp.dot(st.normal);
  std::stable_sort(st.slices.begin(), st.slices.end(), [](const Slice& a, const Slice& b) { return a.pos < b.pos; });

  const size_t n = st.slices.size();
  st.out_slices = static_cast<int64_t>(n);
  if (n == 1) {
    st.spacing_k = first.spacing_between ? *first.spacing_between : first.slice_thickness.value_or(1.0);
    if (!first.spacing_between && !first.slice_thickness)
      notes.push_back("one slice without SpacingBetweenSlices (0018,0088) or SliceThickness (0018,0050): "
                      "assumed a slice spacing of 1 mm");
    return st;
  }

  // gaps: duplicates are always refused; uneven gaps unless resampling
  std::vector<double> gaps(n - 1);
  for (size_t i = 0; i + 1 < n; ++i) gaps[i] = st.slices[i + 1].pos - st.slices[i].pos;
  const double median = median_of(gaps);
  std::vector<std::string> duplicates, uneven;
  double largest_gap = 0.0;
  for (size_t i = 0; i + 1 < n; ++i) {
    const std::string where = "z=" + fmt(st.slices[i].pos) + " and z=" + fmt(st.slices[i + 1].pos) + " mm (" +
                              slice_label_pair(st, files, i, i + 1) + ")";
    if (gaps[i] < std::max(1e-4, 0.01 * median)) {
      duplicates.push_back(slice_label_pair(st, files, i, i + 1) + " at z=" + fmt(st.slices[i].pos) + " mm");
    } else if (std::abs(gaps[i] - median) > 0.01 * median) {
      uneven.push_back("gap of " + fmt(gaps[i]) + " mm between slice positions " + where);
      largest_gap = std::max(largest_gap, gaps[i]);
    }
  }
  if (!duplicates.empty()) {
    const size_t shown = std::min<size_t>(duplicates.size(), 5);
    std::string detail = "duplicate slice positions: " +
                         join(std::vector<std::string>(duplicates.begin(), duplicates.begin() + shown), "; ");
    if (duplicates.size() > shown) detail += "; and " + std::to_string(duplicates.size() - shown) + " more";
    throw InputError(subject, detail + " share a position; the series may hold several acquisitions: put each in "
                                       "a folder of its own");
  }

  // tilt: the slice origins must advance along the normal
  const Vec3 travel = st.slices.back().ipp - st.slices.front().ipp;
  const double tilt_deg =
      std::acos(std::clamp(std::abs(travel.dot(st.normal)) / travel.norm(), 0.0, 1.0)) * 180.0 / kPi;
  const bool tilted = tilt_deg > 0.5;
  const double tag_tilt = first.gantry_tilt.value_or(0.0);

  std::vector<std::string> problems;
  if (!uneven.empty()) {
    const size_t shown = std::min<size_t>(uneven.size(), 5);
    std::string p = "missing slices or uneven spacing: " +
                    join(std::vector<std::string>(uneven.begin(), uneven.begin() + shown), "; ");
    if (uneven.size() > shown) p += "; and " + std::to_string(uneven.size() - shown) + " more";
    problems.push_back(p + "; the median spacing is " + fmt(median) + " mm");
  }
  if (tilted)
    problems.push_back("gantry tilt: the slice origins advance at " + fmt(tilt_deg, 1) +
                       " degrees to the slice normal" +
                       (tag_tilt != 0.0 ? " (GantryDetectorTilt (0018,1120) " + num(tag_tilt) + " degrees)" : ""));
  else if (tag_tilt != 0.0)
    notes.push_back("GantryDetectorTilt (0018,1120) is " + num(tag_tilt) +
                    " degrees, but the slice origins advance along the slice normal (the orientation includes "
                    "the tilt): read as a regular grid");
  if (!problems.empty() && !options.resample_nonuniform)
    throw InputError(subject, join(problems, "; ") + "; pass --resample-nonuniform to resample onto a regular grid");

  if (problems.empty()) {
    st.spacing_k = (st.slices.back().pos - st.slices.front().pos) / static_cast<double>(n - 1);
    return st;
  }

  // resampling onto a regular grid along the normal at (about) the median spacing
  const double extent = st.slices.back().pos - st.slices.front().pos;
  const double count = std::round(extent / median) + 1.0;
  if (count > 16384.0)
    throw InputError(subject, "resampling would need " + fmt(count, 0) + " slices at " + fmt(median) +
                                  " mm spacing; refusing");
  st.resample = true;
  st.out_slices = static_cast<int64_t>(count);
  st.spacing_k = extent / (count - 1.0);
  if (tilted) {
    const Vec3 ipp0 = st.slices.front().ipp;
    for (Slice& s : st.slices) {
      const Vec3 d = s.ipp - ipp0 - (s.pos - st.slices.front().pos) * st.normal;
      s.shift_px = Eigen::Vector2d(d.dot(st.row) / st.spacing_i, d.dot(st.col) / st.spacing_j);
    }
    notes.push_back("corrected a gantry tilt of " + fmt(tilt_deg, 1) +
                    " degrees: each slice was shifted in-plane (bilinear) onto a grid along the slice normal");
  }
  if (!uneven.empty())
    notes.push_back("missing slices or uneven spacing (largest gap " + fmt(largest_gap) + " mm, median " +
                    fmt(median) + " mm): resampled " + std::to_string(n) + " slices onto a regular grid of " +
                    std::to_string(st.out_slices) + " slices at " + fmt(st.spacing_k, 3) +
                    " mm (linear interpolation between slices)");
  else
    notes.push_back("resampled " + std::to_string(n) + " slices onto a regular grid of " +
                    std::to_string(st.out_slices) + " slices at " + fmt(st.spacing_k, 3) + " mm");
  return st;
}

// ---- pixels ------------------------------------------------------------------------------------

struct PixelOverflow {};  // an int16 read met a value that does not fit

template <class T> constexpr itk::IOComponentEnum itk_component();
template <> constexpr itk::IOComponentEnum itk_component<int16_t>() { return itk::IOComponentEnum::SHORT; }
template <> constexpr itk::IOComponentEnum itk_component<float>() { return itk::IOComponentEnum::FLOAT; }

template <class T, class S>
void convert_into(const S* src, T* dst, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    if constexpr (std::is_integral_v<T>) {
      const double v = std::is_integral_v<S> ? static_cast<double>(src[i]) : std::round(static_cast<double>(src[i]));
      if (!(v >= std::numeric_limits<T>::lowest() && v <= std::numeric_limits<T>::max())) throw PixelOverflow{};
      dst[i] = static_cast<T>(v);
    } else {
      dst[i] = static_cast<T>(src[i]);
    }
  }
}

template <class T>
void convert_buffer(itk::IOComponentEnum type, const char* src, T* dst, size_t n, const fs::path& file) {
  using C = itk::IOComponentEnum;
  switch (type) {
    case C::UCHAR: return convert_into(reinterpret_cast<const uint8_t*>(src), dst, n);
    case C::CHAR: return convert_into(reinterpret_cast<const int8_t*>(src), dst, n);
    case C::USHORT: return convert_into(reinterpret_cast<const uint16_t*>(src), dst, n);
    case C::SHORT: return convert_into(reinterpret_cast<const int16_t*>(src), dst, n);
    case C::UINT: return convert_into(reinterpret_cast<const uint32_t*>(src), dst, n);
    case C::INT: return convert_into(reinterpret_cast<const int32_t*>(src), dst, n);
    case C::FLOAT: return convert_into(reinterpret_cast<const float*>(src), dst, n);
    case C::DOUBLE: return convert_into(reinterpret_cast<const double*>(src), dst, n);
    default:
      throw InputError(file.string(), std::string("unsupported DICOM pixel type ") +
                                          itk::ImageIOBase::GetComponentTypeAsString(type));
  }
}

// a file's pixel reader after ReadImageInformation. ReadImageInformation sets a GDCM global (the
// forced rescale), so it runs on one thread only; Read may then run on several
using PixelIO = itk::GDCMImageIO::Pointer;

PixelIO open_pixels(const FileInfo& f) {
  try {
    PixelIO io = itk::GDCMImageIO::New();
    io->SetFileName(f.path.string());
    io->ReadImageInformation();
    if (io->GetNumberOfComponents() != 1)
      throw InputError(f.path.string(), "colour pixels (" + std::to_string(io->GetNumberOfComponents()) +
                                            " components); only scalar images are read");
    const size_t frames = io->GetNumberOfDimensions() > 2 ? io->GetDimensions(2) : 1;
    if (static_cast<int64_t>(io->GetDimensions(0)) != f.columns ||
        static_cast<int64_t>(io->GetDimensions(1)) != f.rows || static_cast<int64_t>(frames) != f.frames)
      throw InputError(f.path.string(), "the pixel data is " + std::to_string(io->GetDimensions(0)) + "x" +
                                            std::to_string(io->GetDimensions(1)) + "x" + std::to_string(frames) +
                                            ", the header said " + std::to_string(f.columns) + "x" +
                                            std::to_string(f.rows) + "x" + std::to_string(f.frames));
    return io;
  } catch (const itk::ExceptionObject& e) {
    throw InputError(f.path.string(), std::string("cannot read the DICOM image: ") + e.GetDescription());
  }
}

// reads all frames of an opened file (rescaled) into dst, which holds columns*rows*frames values
template <class T>
void read_opened(itk::GDCMImageIO& io, const FileInfo& f, T* dst, std::vector<char>& scratch) {
  try {
    const size_t n = static_cast<size_t>(f.columns * f.rows * f.frames);
    const itk::IOComponentEnum type = io.GetComponentType();
    if (type == itk_component<T>()) {
      io.Read(dst);
      return;
    }
    scratch.resize(static_cast<size_t>(io.GetImageSizeInBytes()));
    io.Read(scratch.data());
    convert_buffer(type, scratch.data(), dst, n, f.path);
  } catch (const itk::ExceptionObject& e) {
    throw InputError(f.path.string(), std::string("cannot read the DICOM pixel data: ") + e.GetDescription());
  }
}

template <class T>
void read_file_pixels(const FileInfo& f, T* dst, std::vector<char>& scratch) {
  const PixelIO io = open_pixels(f);
  read_opened(*io, f, dst, scratch);
}

// runs work(i, scratch) for i < n on up to 8 threads; the calling thread takes part and alone
// reports progress; the first exception stops the rest and is rethrown here
template <class Work, class OnDone>
void parallel_for(size_t n, Work&& work, OnDone&& on_done) {
  const size_t threads = std::min<size_t>({n, 8, std::max(1u, std::thread::hardware_concurrency())});
  std::atomic<size_t> next{0}, done{0};
  std::atomic<bool> failed{false};
  std::exception_ptr error;
  std::mutex error_mutex;
  const auto run = [&](bool reporter) {
    std::vector<char> scratch;
    for (size_t i; !failed && (i = next++) < n;) {
      try {
        work(i, scratch);
      } catch (...) {
        const std::lock_guard<std::mutex> lock(error_mutex);
        if (!error) error = std::current_exception();
        failed = true;
      }
      ++done;
      if (reporter) on_done(done.load());
    }
  };
  std::vector<std::thread> pool;
  for (size_t t = 1; t < threads; ++t) pool.emplace_back(run, false);
  run(true);
  for (std::thread& t : pool) t.join();
  if (error) std::rethrow_exception(error);
}

// progress over the pixel-reading part of the stage
struct ProgressSpan {
  Progress& progress;
  double from, to;
  void at(double fraction) const { progress.update(from + (to - from) * fraction); }
};

template <class T>
void permute_slices(std::vector<T>& voxels, size_t slice, const std::vector<size_t>& src_of) {
  // out[k] = in[src_of[k]], in place, one slice of scratch per cycle
  std::vector<bool> done(src_of.size(), false);
  std::vector<T> tmp(slice);
  for (size_t start = 0; start < src_of.size(); ++start) {
    if (done[start] || src_of[start] == start) continue;
    std::copy_n(voxels.begin() + static_cast<std::ptrdiff_t>(start * slice), slice, tmp.begin());
    size_t j = start;
    while (true) {
      done[j] = true;
      const size_t src = src_of[j];
      T* dst = voxels.data() + j * slice;
      if (src == start) {
        std::copy(tmp.begin(), tmp.end(), dst);
        break;
      }
      std::copy_n(voxels.data() + src * slice, slice, dst);
      j = src;
    }
  }
}

template <class T>
Image<T> read_regular(const Stack& st, const std::vector<FileInfo>& files, const ProgressSpan& pr) {
  Image<T> img(st.geometry());
  const size_t slice = static_cast<size_t>(st.columns * st.rows);
  if (st.multiframe) {
    std::vector<char> scratch;
    read_file_pixels(files[0], img.voxels.data(), scratch);
    std::vector<size_t> src_of(st.slices.size());
    for (size_t k = 0; k < st.slices.size(); ++k) src_of[k] = static_cast<size_t>(st.slices[k].frame);
    permute_slices(img.voxels, slice, src_of);
    pr.at(1.0);
    return img;
  }
  // headers on this thread (a tenth of the time), then pixels decoded in parallel into their slots
  const size_t n = st.slices.size();
  std::vector<PixelIO> ios(n);
  for (size_t k = 0; k < n; ++k) {
    ios[k] = open_pixels(files[st.slices[k].file]);
    pr.at(0.1 * static_cast<double>(k + 1) / static_cast<double>(n));
  }
  parallel_for(
      n,
      [&](size_t k, std::vector<char>& scratch) {
        read_opened(*ios[k], files[st.slices[k].file], img.voxels.data() + k * slice, scratch);
        ios[k] = nullptr;  // frees the header copy
      },
      [&](size_t done) { pr.at(0.1 + 0.9 * static_cast<double>(done) / static_cast<double>(n)); });
  return img;
}

// input slices (sorted order) for resampling, as float; single-frame files stream through a
// two-slice cache, a multi-frame file is held whole
template <class T>
class SliceSource {
 public:
  SliceSource(const Stack& st, const std::vector<FileInfo>& files)
      : st_(st), files_(files), slice_(static_cast<size_t>(st.columns * st.rows)) {
    if (st.multiframe) {
      std::vector<T> raw(slice_ * st.slices.size());
      read_file_pixels(files[0], raw.data(), scratch_);
      whole_.assign(raw.begin(), raw.end());
    }
  }
  // the slice's values and its minimum (the padding value outside it)
  const std::vector<float>& get(size_t s, float* min_value) {
    Entry& e = fetch(s);
    *min_value = e.min;
    return e.values;
  }

 private:
  struct Entry {
    size_t index = std::numeric_limits<size_t>::max();
    std::vector<float> values;
    float min = 0.0f;
    uint64_t used = 0;
  };
  Entry& fetch(size_t s) {
    ++clock_;
    for (Entry& e : cache_)
      if (e.index == s) {
        e.used = clock_;
        return e;
      }
    Entry& e = cache_[0].used <= cache_[1].used ? cache_[0] : cache_[1];
    e.index = s;
    e.used = clock_;
    e.values.resize(slice_);
    if (st_.multiframe) {
      const size_t frame = static_cast<size_t>(st_.slices[s].frame);
      std::copy_n(whole_.begin() + static_cast<std::ptrdiff_t>(frame * slice_), slice_, e.values.begin());
    } else {
      typed_.resize(slice_);
      read_file_pixels(files_[st_.slices[s].file], typed_.data(), scratch_);
      std::copy(typed_.begin(), typed_.end(), e.values.begin());
    }
    e.min = e.values.empty() ? 0.0f : *std::min_element(e.values.begin(), e.values.end());
    return e;
  }

  const Stack& st_;
  const std::vector<FileInfo>& files_;
  size_t slice_;
  std::vector<float> whole_;
  std::vector<T> typed_;
  std::vector<char> scratch_;
  Entry cache_[2];
  uint64_t clock_ = 0;
};

// bilinear sample of a slice at continuous pixel (x, y); `pad` outside
float sample(const std::vector<float>& v, int64_t nx, int64_t ny, double x, double y, float pad) {
  constexpr double eps = 1e-6;
  if (x < -eps || y < -eps || x > static_cast<double>(nx - 1) + eps || y > static_cast<double>(ny - 1) + eps)
    return pad;
  x = std::clamp(x, 0.0, static_cast<double>(nx - 1));
  y = std::clamp(y, 0.0, static_cast<double>(ny - 1));
  const int64_t x0 = std::min<int64_t>(static_cast<int64_t>(x), std::max<int64_t>(nx - 2, 0));
  const int64_t y0 = std::min<int64_t>(static_cast<int64_t>(y), std::max<int64_t>(ny - 2, 0));
  const int64_t x1 = std::min(x0 + 1, nx - 1), y1 = std::min(y0 + 1, ny - 1);
  const double fx = x - static_cast<double>(x0), fy = y - static_cast<double>(y0);
  const auto at = [&](int64_t i, int64_t j) { return static_cast<double>(v[static_cast<size_t>(i + nx * j)]); };
  const double top = at(x0, y0) * (1 - fx) + at(x1, y0) * fx;
  const double bottom = at(x0, y1) * (1 - fx) + at(x1, y1) * fx;
  return static_cast<float>(top * (1 - fy) + bottom * fy);
}

template <class T>
Image<T> read_resampled(const Stack& st, const std::vector<FileInfo>& files, const ProgressSpan& pr) {
  Image<T> img(st.geometry());
  SliceSource<T> source(st, files);
  const int64_t nx = st.columns, ny = st.rows;
  const size_t slice = static_cast<size_t>(nx * ny);
  const double p0 = st.slices.front().pos;
  const size_t n = st.slices.size();
  size_t a = 0;
  std::vector<double> plane(slice);
  for (int64_t k = 0; k < st.out_slices; ++k) {
    const double t = p0 + static_cast<double>(k) * st.spacing_k;
    while (a + 2 < n && st.slices[a + 1].pos <= t) ++a;
    const Slice& sa = st.slices[a];
    const Slice& sb = st.slices[a + 1];
    double w = std::clamp((t - sa.pos) / (sb.pos - sa.pos), 0.0, 1.0);
    if (w < 1e-6) w = 0.0;
    if (w > 1.0 - 1e-6) w = 1.0;
    std::fill(plane.begin(), plane.end(), 0.0);
    // accumulate (1-w) * slice a + w * slice b, each shifted by its in-plane offset
    for (const auto& [s, weight] : {std::pair<const Slice*, double>{&sa, 1.0 - w}, {&sb, w}}) {
      if (weight == 0.0) continue;
      float pad = 0.0f;
      const std::vector<float>& v = source.get(static_cast<size_t>(s == &sa ? a : a + 1), &pad);
      const double dx = s->shift_px.x(), dy = s->shift_px.y();
      const bool whole = dx == std::round(dx) && dy == std::round(dy);
      for (int64_t j = 0; j < ny; ++j)
        for (int64_t i = 0; i < nx; ++i) {
          double value;
          if (whole) {
            const int64_t x = i - static_cast<int64_t>(dx), y = j - static_cast<int64_t>(dy);
            value = x >= 0 && y >= 0 && x < nx && y < ny ? v[static_cast<size_t>(x + nx * y)] : pad;
          } else {
            value = sample(v, nx, ny, static_cast<double>(i) - dx, static_cast<double>(j) - dy, pad);
          }
          plane[static_cast<size_t>(i + nx * j)] += weight * value;
        }
    }
    T* out = img.voxels.data() + static_cast<size_t>(k) * slice;
    if constexpr (std::is_integral_v<T>) {
      for (size_t q = 0; q < slice; ++q) {
        const double r = std::round(plane[q]);
        out[q] = static_cast<T>(std::clamp(r, double(std::numeric_limits<T>::lowest()),
                                           double(std::numeric_limits<T>::max())));
      }
    } else {
      for (size_t q = 0; q < slice; ++q) out[q] = static_cast<T>(plane[q]);
    }
    pr.at(static_cast<double>(k + 1) / static_cast<double>(st.out_slices));
  }
  return img;
}

template <class T>
Image<T> read_stack(const Stack& st, const std::vector<FileInfo>& files, const ProgressSpan& pr) {
  return st.resample ? read_resampled<T>(st, files, pr) : read_regular<T>(st, files, pr);
}

enum class TypeChoice { Int16, Int16Optimistic, Float32 };

// int16 when the rescaled values are integers that fit; float32 otherwise
TypeChoice choose_type(const std::vector<FileInfo>& files) {
  bool proven = true;
  for (const FileInfo& f : files) {
    if (f.slope != 1.0 || f.intercept != std::round(f.intercept) || f.bits_allocated > 32 ||
        (f.bits_allocated == 32 && f.pixel_representation == 0 && f.bits_stored > 31))
      return TypeChoice::Float32;
    const int bits = f.bits_stored > 0 ? f.bits_stored : (f.bits_allocated > 0 ? f.bits_allocated : 16);
    const double lo = f.pixel_representation ? -std::ldexp(1.0, bits - 1) : 0.0;
    const double hi = f.pixel_representation ? std::ldexp(1.0, bits - 1) - 1.0 : std::ldexp(1.0, bits) - 1.0;
    if (lo + f.intercept < -32768.0 || hi + f.intercept > 32767.0) proven = false;
  }
  return proven ? TypeChoice::Int16 : TypeChoice::Int16Optimistic;
}

AnyImage read_pixels(const Stack& st, const std::vector<FileInfo>& files, const ProgressSpan& pr,
                     std::vector<std::string>& notes) {
  const TypeChoice choice = choose_type(files);
  if (choice == TypeChoice::Float32) return read_stack<float>(st, files, pr);
  try {
    return read_stack<int16_t>(st, files, pr);
  } catch (const PixelOverflow&) {
    VASCULAB_DEMAND(choice == TypeChoice::Int16Optimistic, "int16 range proven from the stored bits");
    notes.push_back("the rescaled values do not fit int16: read as float32");
    return read_stack<float>(st, files, pr);
  }
}

// union of the PHI tag names of `files`, in the order of kPhiTags
std::vector<std::string> phi_names(const std::vector<FileInfo>& files) {
  std::set<std::string> present;
  for (const FileInfo& f : files) present.insert(f.phi.begin(), f.phi.end());
  std::vector<std::string> out;
  for (const PhiTag& p : kPhiTags)
    if (present.count(p.name)) out.push_back(p.name);
  return out;
}

}  // namespace

// ---- public ------------------------------------------------------------------------------------

bool is_dicom_file(const fs::path& file) {
  const QuietGdcm quiet;
  std::error_code ec;
  if (!fs::is_regular_file(file, ec)) return false;
  if (has_dicm_preamble(file)) return true;
  if (!starts_like_raw_dicom(file)) return false;
  gdcm::Reader reader;
  reader.SetFileName(file.string().c_str());
  return reader.ReadUpToTag(kPixelData) && has_group8(reader.GetFile().GetDataSet());
}

std::vector<DicomSeriesSummary> list_dicom_series(const fs::path& folder) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) throw InputError(folder.string(), "not a folder");
  const QuietGdcm quiet;
  return summarise(scan_folder(folder, [](size_t, size_t) {}));
}

AnyImage read_dicom(const fs::path& path, const ImageReadOptions& options, ImageReadInfo* info) {
  std::error_code ec;
  const bool folder = fs::is_directory(path, ec);
  if (!folder && !fs::is_regular_file(path, ec)) throw InputError(path.string(), "no such file or folder");
  const QuietGdcm quiet;
  Progress& progress = options.progress ? *options.progress : Progress::none();
  progress.begin("reading DICOM");

  std::vector<std::string> notes;
  std::vector<FileInfo> files;
  if (folder) {
    const FolderScan scan = scan_folder(path, [&](size_t done, size_t total) {
      progress.update(0.1 * static_cast<double>(done) / static_cast<double>(total));
    });
    const std::vector<DicomSeriesSummary> series = summarise(scan);
    const auto listing = [&] {
      std::vector<std::string> lines;
      bool unnamed = false;
      for (const DicomSeriesSummary& s : series) {
        lines.push_back(series_line(s));
        unnamed = unnamed || s.uid.empty();
      }
      if (unnamed)
        lines.push_back("(files without a SeriesInstanceUID cannot be chosen by UID: move them to a folder of "
                        "their own)");
      return join(lines, "\n");
    };
    size_t chosen = 0;
    if (options.series_uid.empty()) {
      if (series.size() > 1)
        throw InputError(path.string(), std::to_string(series.size()) +
                                            " DICOM series in this folder; choose one with --series UID:\n" +
                                            listing());
    } else {
      const auto it = std::find_if(series.begin(), series.end(),
                                   [&](const DicomSeriesSummary& s) { return s.uid == options.series_uid; });
      if (it == series.end())
        throw InputError(path.string(), "no series with SeriesInstanceUID " + options.series_uid +
                                            " in this folder; the series here are:\n" + listing());
      chosen = static_cast<size_t>(it - series.begin());
    }
    const std::set<fs::path> members(series[chosen].files.begin(), series[chosen].files.end());
    for (const FileInfo& f : scan.images)
      if (members.count(f.path)) files.push_back(f);
    if (series.size() > 1)
      notes.push_back("read series " + series[chosen].uid + " (\"" + series[chosen].description + "\", " +
                      std::to_string(series[chosen].slice_count) + " files) of " + std::to_string(series.size()) +
                      " in the folder");
    if (scan.not_dicom > 0)
      notes.push_back("skipped " + std::to_string(scan.not_dicom) + " file" + (scan.not_dicom == 1 ? "" : "s") +
                      " that " + (scan.not_dicom == 1 ? "is" : "are") + " not DICOM");
    if (scan.no_image > 0)
      notes.push_back("skipped " + std::to_string(scan.no_image) + " DICOM file" + (scan.no_image == 1 ? "" : "s") +
                      " without an image (such as DICOMDIR)");
  } else {
    FileInfo f;
    switch (scan_file(path, &f)) {
      case ScanOutcome::NotDicom: throw InputError(path.string(), "not a DICOM file");
      case ScanOutcome::NoImage: throw InputError(path.string(), "a DICOM file without an image (no pixel data)");
      case ScanOutcome::Image: break;
    }
    if (!options.series_uid.empty() && f.series_uid != options.series_uid)
      throw InputError(path.string(), "the file belongs to series " +
                                          (f.series_uid.empty() ? "(no SeriesInstanceUID)" : f.series_uid) +
                                          ", not to the requested " + options.series_uid);
    files.push_back(std::move(f));
    progress.update(0.1);
  }

  const Stack stack = build_stack(files, path.string(), options, notes);
  AnyImage image = read_pixels(stack, files, ProgressSpan{progress, 0.1, 1.0}, notes);

  if (info) {
    info->format = folder ? "DICOM series" : "DICOM file";
    info->dicom = true;
    info->modality = files.front().modality;
    info->series_uid = files.front().series_uid;
    info->series_description = files.front().description;
    info->file_count = files.size();
    info->phi_tags = phi_names(files);
    info->notes.insert(info->notes.end(), notes.begin(), notes.end());
  }
  progress.end();
  return image;
}

}  // namespace vasculab
