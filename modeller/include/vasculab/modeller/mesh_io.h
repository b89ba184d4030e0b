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

/// Writes a centreline as .vtp (or legacy .vtk): one polyline cell per branch (junction nodes are
/// points shared by their branches), the point array MaximumInscribedSphereRadius (mm), and cell
/// arrays BranchId, ParentBranchId (-1 at a root), Length_mm and BranchName. LPS mm. Atomic.
void write_centreline(const Centreline& centreline, const std::filesystem::path& path);
/// Reads a centreline .vtp/.vtk written by us or by VMTK (polylines with a radius point array;
/// MaximumInscribedSphereRadius, else Radius): points that coincide within 1e-6 mm are welded into
/// one node (VMTK repeats a junction's point in every branch), every polyline becomes a branch
/// (BranchName kept when present), and parents come from ParentBranchId or, when it is absent,
/// from the earlier branch holding the branch's first node. InputError(path) when unreadable, with
/// no radius array or no polyline of two or more points.
Centreline read_centreline(const std::filesystem::path& path, const MeshReadOptions& options = {});

/// Writes points as .vtp (one vertex cell per point, every point_data array kept), atomically.
void write_point_set(const PointSet& points, const std::filesystem::path& path);
/// Reads the points of a .vtp/.vtk polydata (all points, whatever the cells) with their point
/// arrays (radius arrays scaled by options.scale_to_mm). InputError(path) when unreadable or empty.
PointSet read_point_set(const std::filesystem::path& path, const MeshReadOptions& options = {});

const std::vector<std::string>& surface_extensions();
/// True when `path` has a surface extension; for .vtk, when the file's DATASET is POLYDATA.
bool looks_like_surface(const std::filesystem::path& path);

}  // namespace vasculab
