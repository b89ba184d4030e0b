#pragma once
// Surface and centreline files. Coordinates we write are LPS mm; VMTK/Slicer files are RAS, and
// only the caller knows which a file is, so conversion is asked for explicitly.
#include <filesystem>
#include <string>
#include <vector>

#include "vasculab/modeller/mesh.h"

namespace vasculab {

struct MeshReadOptions {
  bool from_ras = false;      ///< negate x and y of every point (RAS -> LPS)
  double scale_to_mm = 1.0;   ///< multiply coordinates by this (10 for cm, 1000 for m)
};

/// Reads a triangle surface: .stl, .obj, .ply, .vtp or legacy .vtk POLYDATA. Polygons with more
/// than three corners are triangulated; lines and vertices are dropped. Throws InputError naming
/// the file for an unknown extension or unreadable content.
SurfaceMesh read_surface(const std::filesystem::path& path, const MeshReadOptions& options = {});

/// Writes a surface by extension (.stl binary, .obj, .ply, .vtp, .vtk), atomically.
void write_surface(const SurfaceMesh& mesh, const std::filesystem::path& path);

/// Writes a centreline as .vtp: one polyline cell per branch, the point array
/// MaximumInscribedSphereRadius (mm), and cell arrays BranchId and BranchName. LPS mm.
void write_centreline(const Centreline& centreline, const std::filesystem::path& path);
/// Reads a centreline .vtp/.vtk written by us or by VMTK (polylines with a radius point array;
/// MaximumInscribedSphereRadius, else Radius): every point becomes a node, every polyline a branch.
Centreline read_centreline(const std::filesystem::path& path, const MeshReadOptions& options = {});

const std::vector<std::string>& surface_extensions();
/// True when `path` has a surface extension; for .vtk, when the file's DATASET is POLYDATA.
bool looks_like_surface(const std::filesystem::path& path);

}  // namespace vasculab
