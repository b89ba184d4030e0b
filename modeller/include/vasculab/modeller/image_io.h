#pragma once
// Reading and writing volumes in our frame (LPS mm). Formats are chosen by extension; a folder or
// a file with a DICOM preamble is read as DICOM. Geometry, the direction matrix included, survives
// read -> write -> read.
#include <filesystem>
#include <string>
#include <vector>

#include "vasculab/modeller/image.h"

namespace vasculab {

class Progress;

struct ImageReadOptions {
  /// DICOM folder holding several series: the SeriesInstanceUID to read. Required then.
  std::string series_uid;
  /// DICOM: resample a series with missing slices, uneven spacing or gantry tilt onto a regular
  /// grid (linear interpolation between slices) instead of refusing it.
  bool resample_nonuniform = false;
  /// Where to report progress (nullptr: nowhere).
  Progress* progress = nullptr;
};

/// What a reader learnt besides the voxels.
struct ImageReadInfo {
  std::string format;                 ///< "MetaImage", "NRRD", "NIfTI", "DICOM series", ...
  std::vector<std::string> notes;     ///< assumptions and decisions, one sentence each
  bool dicom = false;
  std::string modality;               ///< DICOM (0008,0060), e.g. "CT"
  std::vector<std::string> phi_tags;  ///< names of patient-identifying tags present (never values)
  std::string series_uid;             ///< DICOM SeriesInstanceUID read ("" when the files have none)
  std::string series_description;
  size_t file_count = 0;              ///< files read
};

/// Reads a volume from a file or a DICOM folder, in LPS mm. Readable: .mha/.mhd, .nrrd/.nhdr,
/// .nii/.nii.gz, .hdr/.img (Analyze), .gipl/.gipl.gz, .vtk (legacy STRUCTURED_POINTS), .vti, a
/// DICOM file (any name) or a DICOM series folder. 2-D files become one-slice volumes.
/// Throws InputError naming the file and what was wrong (unknown extension, truncated data,
/// vector pixels, unusable DICOM series); RuntimeError for I/O failures.
AnyImage read_image(const std::filesystem::path& path, const ImageReadOptions& options = {},
                    ImageReadInfo* info = nullptr);

/// Writes a volume by extension: .mha, .nrrd, .nii, .nii.gz or .vti, through a temporary file that
/// is renamed into place. Throws InputError for an unsupported extension or a missing folder.
void write_image(const AnyImage& image, const std::filesystem::path& path);

/// Throws InputError naming `path` when write_image cannot write its extension, listing the
/// accepted ones; lets a command refuse a bad output before doing any work.
void require_writable_image_path(const std::filesystem::path& path);

/// Extensions (lower case, with the dot) that read_image / write_image accept by name.
const std::vector<std::string>& readable_image_extensions();
const std::vector<std::string>& writable_image_extensions();
/// True when `path` names something read_image would treat as an image (by extension, a folder,
/// or a DICOM preamble), without reading it whole.
bool looks_like_image(const std::filesystem::path& path);

}  // namespace vasculab
