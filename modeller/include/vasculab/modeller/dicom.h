#pragma once
// DICOM reading with explicit decisions for the awkward cases: several series in one folder,
// missing slices, uneven spacing, gantry tilt and missing geometry tags.
#include <filesystem>
#include <string>
#include <vector>

#include "vasculab/modeller/image_io.h"

namespace vasculab {

/// One series found in a folder.
struct DicomSeriesSummary {
  std::string uid;          ///< SeriesInstanceUID ("" when the files carry none)
  std::string description;  ///< SeriesDescription
  std::string modality;
  size_t slice_count = 0;   ///< number of files (frames are not counted)
  std::vector<std::filesystem::path> files;
};

/// Lists the DICOM series among the files of `folder` (not recursive; non-DICOM files are
/// skipped). Throws InputError when the folder has no DICOM file.
std::vector<DicomSeriesSummary> list_dicom_series(const std::filesystem::path& folder);

/// True when `file` starts with a DICOM preamble ("DICM" at byte 128) or GDCM can parse it.
bool is_dicom_file(const std::filesystem::path& file);

/// Reads a single DICOM file (one slice or a multi-frame volume) or a series folder, sorting
/// slices by their position along the slice normal (not by name or instance number). Applies
/// rescale slope/intercept (CT gives HU). Refuses, with InputError naming the folder:
/// several series without `options.series_uid` (the message lists UID, description and slice
/// count of each); missing slices or spacing that deviates more than 1% from the median (naming
/// the positions around each gap) and gantry tilt, unless `options.resample_nonuniform`.
/// Missing geometry tags are reported in `info->notes` with what was assumed.
AnyImage read_dicom(const std::filesystem::path& path, const ImageReadOptions& options = {},
                    ImageReadInfo* info = nullptr);

}  // namespace vasculab
