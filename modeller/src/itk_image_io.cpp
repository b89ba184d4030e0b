// Image I/O through ITK's ImageIO classes, created explicitly by extension (this build does not
// register ITK's IO factories). Voxels are read straight into our buffer, so a read peaks at one
// copy of the data.
#include <itkGiplImageIO.h>
#include <itkImage.h>
#include <itkImageFileWriter.h>
#include <itkImportImageContainer.h>
#include <itkMetaImageIO.h>
#include <itkNiftiImageIO.h>
#include <itkNrrdImageIO.h>
#include <itkVTKImageIO.h>

#include <algorithm>
#include <fstream>
#include <system_error>

#include "vasculab/common/atomic_file.h"
#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"
#include "vasculab/modeller/dicom.h"
#include "vasculab/modeller/image_io.h"
#include "vtk_image_io.h"

namespace fs = std::filesystem;

namespace vasculab {

namespace {

struct FormatIO {
  itk::ImageIOBase::Pointer io;
  std::string name;
};

// the ITK reader/writer for an extension, or null
FormatIO make_io(const std::string& ext) {
  if (ext == ".mha" || ext == ".mhd") return {itk::MetaImageIO::New(), "MetaImage"};
  if (ext == ".nrrd" || ext == ".nhdr") return {itk::NrrdImageIO::New(), "NRRD"};
  if (ext == ".nii" || ext == ".nii.gz") return {itk::NiftiImageIO::New(), "NIfTI"};
  if (ext == ".hdr" || ext == ".img" || ext == ".img.gz" || ext == ".hdr.gz")
    return {itk::NiftiImageIO::New(), "Analyze 7.5"};
  if (ext == ".gipl" || ext == ".gipl.gz") return {itk::GiplImageIO::New(), "GIPL"};
  if (ext == ".vtk") return {itk::VTKImageIO::New(), "VTK legacy structured points"};
  return {nullptr, ""};
}

std::string itk_message(const itk::ExceptionObject& e) {
  std::string d = e.GetDescription();
  while (!d.empty() && (d.back() == '\n' || d.back() == ' ')) d.pop_back();
  return d;
}

// MetaIO only warns on stdout when raw voxel data is short; check the byte count ourselves.
void check_metaimage_length(const fs::path& path, size_t expected_bytes) {
  std::ifstream f(path, std::ios::binary);
  std::string line, data_file;
  bool compressed = false;
  std::streamoff header_end = 0;
  while (std::getline(f, line)) {
    const auto eq = line.find('=');
    if (eq == std::string::npos) break;
    std::string key = line.substr(0, eq), value = line.substr(eq + 1);
    const auto trim = [](std::string& s) {
      s.erase(0, s.find_first_not_of(" \t\r"));
      s.erase(s.find_last_not_of(" \t\r") + 1);
    };
    trim(key);
    trim(value);
    if (key == "CompressedData") compressed = value == "True" || value == "true";
    if (key == "ElementDataFile") {
      data_file = value;
      header_end = f.tellg();
      break;
    }
  }
  if (compressed || data_file.empty() || data_file.find_first_of(" %") != std::string::npos ||
      data_file == "LIST")
    return;
  std::error_code ec;
  size_t have = 0;
  fs::path raw = path;
  if (data_file == "LOCAL") {
    have = fs::file_size(path, ec) - static_cast<size_t>(header_end);
  } else {
    raw = fs::path(data_file).is_absolute() ? fs::path(data_file) : path.parent_path() / data_file;
    have = fs::file_size(raw, ec);
    if (ec) throw InputError(path.string(), "its voxel data file '" + raw.string() + "' is missing");
  }
  if (!ec && have < expected_bytes)
    throw InputError(raw.string(), "truncated voxel data: " + std::to_string(have) + " bytes where " +
                                       std::to_string(expected_bytes) + " are needed");
}

template <class T>
AnyImage read_voxels(itk::ImageIOBase& io, const ImageGeometry& g, const fs::path& path) {
  Image<T> image(g);
  try {
    io.Read(image.voxels.data());
  } catch (const itk::ExceptionObject& e) {
    throw InputError(path.string(), "cannot read the voxel data (truncated or corrupt file?): " + itk_message(e));
  }
  return image;
}

AnyImage read_with_itk(const fs::path& path, FormatIO fio, ImageReadInfo* info) {
  itk::ImageIOBase& io = *fio.io;
  const std::string file = path.string();
  io.SetFileName(file);
  if (!io.CanReadFile(file.c_str()))
    throw InputError(file, "is not a readable " + fio.name + " file");
  try {
    io.ReadImageInformation();
  } catch (const itk::ExceptionObject& e) {
    throw InputError(file, "cannot read the " + fio.name + " header: " + itk_message(e));
  }
  const unsigned dims = io.GetNumberOfDimensions();
  if (dims < 1 || dims > 4)
    throw InputError(file, "has " + std::to_string(dims) + " dimensions; 2-D and 3-D images are accepted");
  if (dims == 4 && io.GetDimensions(3) != 1)
    throw InputError(file, "is a 4-D series of " + std::to_string(io.GetDimensions(3)) +
                               " volumes; 2-D and 3-D images are accepted");
  if (io.GetNumberOfComponents() != 1)
    throw InputError(file, "has " + std::to_string(io.GetNumberOfComponents()) +
                               " components per voxel (" + io.GetPixelTypeAsString(io.GetPixelType()) +
                               "); only scalar images are accepted");
  ImageGeometry g;
  const unsigned n = std::min(dims, 3u);
  for (unsigned a = 0; a < n; ++a) {
    g.size[a] = static_cast<int64_t>(io.GetDimensions(a));
    g.spacing_mm[a] = io.GetSpacing(a);
    g.origin_mm[a] = io.GetOrigin(a);
    const auto column = io.GetDirection(a);
    for (unsigned r = 0; r < std::min<size_t>(3, column.size()); ++r) g.direction(r, a) = column[r];
  }
  for (unsigned a = n; a < 3; ++a) g.size[a] = 1;
  for (unsigned a = 0; a < 3; ++a)
    if (!(g.spacing_mm[a] > 0.0))
      throw InputError(file, "spacing along axis " + std::to_string(a) + " is " + std::to_string(g.spacing_mm[a]) +
                                 " mm; it must be positive");
  if (std::abs(g.direction.determinant()) < 1e-6)
    throw InputError(file, "the direction matrix is singular");

  itk::ImageIORegion region(dims);
  for (unsigned a = 0; a < dims; ++a) {
    region.SetIndex(a, 0);
    region.SetSize(a, io.GetDimensions(a));
  }
  io.SetIORegion(region);

  if (info) info->format = fio.name;
  if (fio.name == "MetaImage") check_metaimage_length(path, g.voxel_count() * io.GetComponentSize());
  using C = itk::IOComponentEnum;
  switch (io.GetComponentType()) {
    case C::UCHAR: return read_voxels<uint8_t>(io, g, path);
    case C::CHAR: return read_voxels<int8_t>(io, g, path);
    case C::USHORT: return read_voxels<uint16_t>(io, g, path);
    case C::SHORT: return read_voxels<int16_t>(io, g, path);
    case C::UINT: return read_voxels<uint32_t>(io, g, path);
    case C::INT: return read_voxels<int32_t>(io, g, path);
    case C::FLOAT: return read_voxels<float>(io, g, path);
    case C::DOUBLE: return read_voxels<double>(io, g, path);
    default:
      throw InputError(file, "voxel type " + io.GetComponentTypeAsString(io.GetComponentType()) +
                                 " is not supported; accepted: 8/16/32-bit integers, float, double");
  }
}

template <class T>
void write_with_itk(const Image<T>& image, itk::ImageIOBase* io, const fs::path& temp) {
  using ItkImage = itk::Image<T, 3>;
  const ImageGeometry& g = image.geometry;
  auto out = ItkImage::New();
  typename ItkImage::RegionType region;
  typename ItkImage::SpacingType spacing;
  typename ItkImage::PointType origin;
  typename ItkImage::DirectionType direction;
  for (unsigned a = 0; a < 3; ++a) {
    region.SetIndex(a, 0);
    region.SetSize(a, static_cast<itk::SizeValueType>(g.size[a]));
    spacing[a] = g.spacing_mm[a];
    origin[a] = g.origin_mm[a];
    for (unsigned c = 0; c < 3; ++c) direction(a, c) = g.direction(a, c);
  }
  out->SetRegions(region);
  out->SetSpacing(spacing);
  out->SetOrigin(origin);
  out->SetDirection(direction);
  // borrow our buffer: ITK neither copies nor frees it
  out->GetPixelContainer()->SetImportPointer(const_cast<T*>(image.voxels.data()), image.voxels.size(), false);
  auto writer = itk::ImageFileWriter<ItkImage>::New();
  writer->SetImageIO(io);
  writer->SetFileName(temp.string());
  writer->SetInput(out);
  writer->Update();
}

}  // namespace

const std::vector<std::string>& readable_image_extensions() {
  static const std::vector<std::string> ext{".mha", ".mhd", ".nrrd", ".nhdr", ".nii", ".nii.gz", ".hdr", ".img",
                                            ".gipl", ".gipl.gz", ".vtk", ".vti", ".dcm"};
  return ext;
}

const std::vector<std::string>& writable_image_extensions() {
  static const std::vector<std::string> ext{".mha", ".nrrd", ".nii", ".nii.gz", ".vti"};
  return ext;
}

namespace {
bool vtk_legacy_is_image(const fs::path& path) {
  std::ifstream f(path, std::ios::binary);
  std::string line;
  for (int i = 0; i < 6 && std::getline(f, line); ++i)
    if (line.rfind("DATASET", 0) == 0) return line.find("STRUCTURED_POINTS") != std::string::npos;
  return false;
}
}  // namespace

bool looks_like_image(const fs::path& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) return true;
  const std::string ext = lower_extension(path);
  if (ext == ".vtk") return vtk_legacy_is_image(path);
  const auto& r = readable_image_extensions();
  if (std::find(r.begin(), r.end(), ext) != r.end()) return true;
  return fs::is_regular_file(path, ec) && is_dicom_file(path);
}

AnyImage read_image(const fs::path& path, const ImageReadOptions& options, ImageReadInfo* info) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError(path.string(), "no such file or folder");
  if (fs::is_directory(path, ec)) return read_dicom(path, options, info);
  const std::string ext = lower_extension(path);
  if (ext == ".vti") {
    if (info) info->format = "VTK XML image";
    return detail::read_vti(path);
  }
  if (ext == ".dcm" || (ext != ".vtk" && !make_io(ext).io && is_dicom_file(path)))
    return read_dicom(path, options, info);
  FormatIO fio = make_io(ext);
  if (!fio.io)
    throw InputError(path.string(), "unknown image extension '" + ext + "'; accepted: " +
                                        join(readable_image_extensions()) + ", a DICOM file or a DICOM folder");
  if (ext == ".vtk" && !vtk_legacy_is_image(path))
    throw InputError(path.string(), "is not a legacy VTK STRUCTURED_POINTS image (read meshes with a mesh command)");
  return read_with_itk(path, std::move(fio), info);
}

void require_writable_image_path(const fs::path& path) {
  const std::string ext = lower_extension(path);
  const auto& w = writable_image_extensions();
  if (std::find(w.begin(), w.end(), ext) == w.end())
    throw InputError(path.string(), "cannot write images as '" + ext + "'; accepted: " + join(w));
}

void write_image(const AnyImage& image, const fs::path& path) {
  require_writable_image_path(path);
  const std::string ext = lower_extension(path);
  const ImageGeometry& g = geometry_of(image);
  if (g.voxel_count() == 0) throw InputError(path.string(), "refusing to write an empty image");
  AtomicOutput out(path);
  if (ext == ".vti") {
    detail::write_vti(image, out.temp_path());
  } else {
    FormatIO fio = make_io(ext);
    if (auto* meta = dynamic_cast<itk::MetaImageIO*>(fio.io.GetPointer())) meta->SetDoublePrecision(17);
    fio.io->SetUseCompression(ext == ".nii.gz" || ext == ".nrrd");
    try {
      std::visit([&](const auto& im) { write_with_itk(im, fio.io.GetPointer(), out.temp_path()); }, image);
    } catch (const itk::ExceptionObject& e) {
      throw RuntimeError(path.string() + ": cannot write " + fio.name + ": " + itk_message(e));
    }
  }
  out.commit();
}

}  // namespace vasculab
