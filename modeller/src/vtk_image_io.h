#pragma once
// internal: .vti through VTK (vtk_io.cpp), used by the image I/O dispatcher.
#include <filesystem>

#include "vasculab/modeller/image.h"

namespace vasculab::detail {
AnyImage read_vti(const std::filesystem::path& path);
void write_vti(const AnyImage& image, const std::filesystem::path& temp_path);
}  // namespace vasculab::detail
