#pragma once
// 8-bit grey PNG pictures (VTK's PNG writer behind a plain function; vtk_snapshot.cpp).
#include <cstdint>
#include <filesystem>
#include <vector>

namespace vasculab {

/// Writes `pixels` (width x height bytes, row-major, the first row the picture's top) as an 8-bit
/// grey PNG, atomically. Throws InputError("image") when the sizes disagree, RuntimeError when the
/// file cannot be written.
void write_png_gray8(const std::vector<uint8_t>& pixels, int width, int height, const std::filesystem::path& path);

}  // namespace vasculab
