#pragma once
// The model bundle: the folder a recipe build leaves (manifest.json and nine artefacts, format in
// issue 6 and below), the one immutable VesselModel the simulator loads from it, the lumen's signed
// distance, the openings file, and the bundle validator. Positions LPS mm, distances mm.
//
// A bundle folder holds manifest.json ({"format": "vasculab-bundle", "format_version": 1,
// "units": "mm", "frame": "LPS", "source": {...}, "recipe": {...}, "steps": [...],
// "artefacts": {"<file>": {"sha256", "bytes"}}}) and lumen.mha (uint8 mask), lumen_sdf.mha
// (float32, same grid), surface.vtp (closed outward lumen), surface_open.vtp (clipped at the
// openings), centreline.vtp, wall.vtu (tetrahedra, regions lumen/wall), openings.json,
// landmarks.json and preview.png.
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "vasculab/modeller/image.h"
#include "vasculab/modeller/mesh.h"
#include "vasculab/modeller/mesh_repair.h"
#include "vasculab/modeller/phantom.h"
#include "vasculab/modeller/surface_index.h"

namespace vasculab {

class Progress;

// ---- signed distance -------------------------------------------------------------------------

/// Signed distance (mm) from each voxel centre of `mask` (nonzero = lumen) to the lumen wall, on
/// the mask's grid: negative inside, positive outside. The wall is the 0.5 level of the mask as
/// marching cubes draws it (contour_mask with padding: midway between face-adjacent inside and
/// outside voxel centres, and half a voxel beyond the image border where the lumen touches it), so
/// the zero level sits on the wall, not on the boundary voxels' centres as a plain distance map
/// (e.g. ITK's Maurer) would put it. Voxels with a 26-neighbour of the other label get the exact
/// distance to those triangles; every other voxel the distance to the wall point of its nearest
/// such voxel (exact Euclidean feature transform, then a forward and a backward sweep taking a
/// neighbour's wall point when nearer): within about 0.2 of the largest spacing of the exact
/// distance. Anisotropic spacing and the direction matrix are honoured. The sign always agrees with
/// the mask. About 3 s and 28 bytes per voxel for 200x200x300 voxels. InputError("mask") for an
/// empty mask, one with no inside or no outside voxel, or more than 2^31 - 1 voxels.
Image<float> lumen_signed_distance_mm(const Image<uint8_t>& mask);

// ---- openings --------------------------------------------------------------------------------

/// One inlet or outlet of the open lumen surface: the planar opening (mesh_repair.h's
/// SurfaceOpening: name "<branch>_inlet", "<branch>_outlet" or "opening_<k>", area centroid in
/// LPS mm, outward unit normal, polygon area; perimeter and loop size when computed, 0 when read
/// from openings.json) with its equivalent radius and the centreline branch it ends.
struct BundleOpening : SurfaceOpening {
  double radius_mm = 0.0;  ///< sqrt(area / pi)
  std::string branch;      ///< centreline branch name ("" when no end is near)
};

/// One opening per boundary loop of `open` (in mesh_boundary_loops order; centre, normal and area
/// from opening_of_loop). Named after the centreline end (a degree-one node) nearest the centre:
/// a branch's first node gives "<branch>_inlet", its last "<branch>_outlet" (unnamed branches are
/// "branch<b>", as clip_ends names them); "opening_<k>" (k the loop's index) and branch "" when no
/// end lies within 2 opening radii.
std::vector<BundleOpening> bundle_openings(const SurfaceMesh& open, const Centreline& centreline);

/// openings.json text: {"frame": "LPS", "units": "mm", "openings": [{"name", "centre_mm",
/// "normal", "radius_mm", "area_mm2", "branch"}]}; numbers round-trip exactly.
std::string openings_json(const std::vector<BundleOpening>& openings);
/// Reads openings.json. InputError(path) naming the field when unreadable, not LPS mm, or a field
/// is missing or of the wrong type.
std::vector<BundleOpening> read_openings_json(const std::filesystem::path& path);

/// Reads landmarks.json as the phantom writes it ({"frame": "LPS", "units": "mm", "landmarks":
/// {"name": [x, y, z]}}; may be empty), in the file's key order. InputError(path) otherwise.
std::vector<Landmark> read_landmarks_json(const std::filesystem::path& path);

// ---- manifest --------------------------------------------------------------------------------

/// The artefact file names every bundle holds, in the manifest's order.
const std::vector<std::string>& bundle_artefact_names();

struct BundleStep {
  std::string id, tool, tool_version, key;
  double seconds = 0.0;   ///< run time of the step (0 when cached)
  bool cached = false;
};

struct BundleArtefact {
  std::string sha256;     ///< 64 lowercase hex digits
  uint64_t bytes = 0;
};

/// What manifest.json says, parsed.
struct BundleManifest {
  std::string format;               ///< "vasculab-bundle"
  int format_version = 0;           ///< 1
  std::string units, frame;         ///< "mm", "LPS"
  std::string created_by;
  std::string source_kind, source_path_name, source_content_sha256;
  bool has_source_geometry = false;
  ImageGeometry source_geometry;
  std::vector<BundleStep> steps;
  std::map<std::string, BundleArtefact> artefacts;   ///< by file name
  std::string json;                 ///< the manifest text as read
};

/// Parses manifest.json's text; `source` names it in messages. Only the JSON structure is checked
/// here (InputError(source, field) for bad JSON or a field of the wrong type); format, version,
/// units and frame are checked by load_bundle and validate_bundle.
BundleManifest parse_bundle_manifest(const std::string& text, const std::string& source);

// ---- the model -------------------------------------------------------------------------------

/// The rest geometry of one vessel model, as loaded from a bundle: one immutable value whose
/// copies share the data (cheap to copy, safe to read from several threads).
class VesselModel {
 public:
  VesselModel();   ///< an empty model (no voxels, no meshes)

  const BundleManifest& manifest() const;
  const std::string& manifest_json() const { return manifest().json; }
  const Image<uint8_t>& lumen() const;        ///< 1 inside
  const Image<float>& lumen_sdf() const;      ///< mm, negative inside, lumen's grid
  const SurfaceMesh& surface() const;         ///< closed, outward
  const SurfaceMesh& surface_open() const;    ///< clipped at the openings
  const Centreline& centreline() const;
  const TetMesh& wall() const;                ///< regions kRegionLumen / kRegionWall
  const std::vector<BundleOpening>& openings() const;
  const std::vector<Landmark>& landmarks() const;
  const std::filesystem::path& path() const;  ///< the bundle folder ("" for an empty model)

  /// Signed distance (mm, negative inside) at the LPS point `p_lps_mm`: trilinear interpolation of
  /// lumen_sdf through the image's direction matrix (on the vessel's axis this rounds the distance's
  /// ridge off by up to about half a voxel). Outside the box of voxel centres: the value at the
  /// box's nearest point plus the distance to it, an upper bound of the true signed distance (it is
  /// 1-Lipschitz), so a point beyond the grid is never reported deeper inside than it can be: the
  /// conservative choice for contact. +infinity for an empty model. Allocation-free, O(1).
  double sdf_mm(const Vec3& p_lps_mm) const;
  /// The same distance, and its gradient (unit-free, about unit length near the wall) in
  /// `gradient`: the exact derivative of the trilinear interpolant (one-sided on voxel faces), and
  /// outside the box the derivative of the added distance. Zero gradient for an empty model.
  double sdf_mm(const Vec3& p_lps_mm, Vec3& gradient) const;
  /// True when the model has a lumen signed distance (a loaded bundle or vessel_model_from_sdf).
  bool has_lumen() const;
  /// True when the model has an indexed closed surface for closest_on_surface (a loaded bundle with
  /// a non-empty surface.vtp, or vessel_model_from_sdf with a surface).
  bool has_surface() const;
  /// The exact closest point of the closed lumen surface to the LPS point `p_lps_mm` when within
  /// `max_distance_mm` (mm, inclusive; infinity for no bound), in `hit` (LPS mm, outward unit
  /// pseudo-normal, signed distance negative inside, index into surface().triangles); false when
  /// none is or the model has no surface. Allocation-free, O(log triangles); safe from several
  /// threads (SurfaceIndex::closest).
  /// `hint_triangle`: as SurfaceIndex::closest (the last hit's triangle for a point that moved
  /// little: faster, the same answer).
  bool closest_on_surface(const Vec3& p_lps_mm, double max_distance_mm, SurfaceHit& hit, int hint_triangle = -1) const;

  struct Data;

 private:
  std::shared_ptr<const Data> data_;
  friend VesselModel load_bundle(const std::filesystem::path& dir);
  friend VesselModel vessel_model_from_sdf(Image<float> sdf_mm);
  friend VesselModel vessel_model_from_sdf(Image<float> sdf_mm, SurfaceMesh surface);
};

/// A model holding only a lumen: `sdf_mm` (mm, negative inside) and the mask sdf < 0 on its grid,
/// no meshes, centreline or openings. For analytic test scenes (a straight or curved tube) and
/// for lumens built directly from a phantom. InputError("signed distance") for an empty image.
VesselModel vessel_model_from_sdf(Image<float> sdf_mm);

/// The same model with `surface` (mm, LPS, closed and outward, e.g. contour_mask of the lumen) as
/// surface(), indexed for closest_on_surface. InputError("signed distance") as above, and
/// InputError("surface") for a surface with no triangle or a bad one (see SurfaceIndex).
VesselModel vessel_model_from_sdf(Image<float> sdf_mm, SurfaceMesh surface);

/// Loads a bundle folder: checks manifest.json (format "vasculab-bundle", format_version 1,
/// units "mm", frame "LPS") and that each of the nine artefacts is listed, present and has the
/// listed sha256, then reads them all and indexes surface.vtp for closest_on_surface (about 70 ms
/// per 100k triangles). InputError naming the file and what is wrong otherwise
/// (missing, hash mismatch, unsupported version, units not mm, frame not LPS, unreadable, the SDF
/// not on the lumen's grid). Does not run validate_bundle's geometric checks.
VesselModel load_bundle(const std::filesystem::path& dir);

// ---- validation ------------------------------------------------------------------------------

/// One problem of a bundle: the file (relative to the bundle), the check that failed (e.g.
/// "sha256", "closed", "sign") and what was found.
struct BundleIssue {
  std::string file, check, detail;
};

/// Checks everything a simulator relies on and returns EVERY problem (empty: valid):
///  - manifest.json: "present", "parse", "format", "format_version" (1), "units" (mm), "frame" (LPS);
///  - each artefact: "listed" in the manifest, "present", "sha256" matching, "readable";
///  - lumen.mha: "type" uint8; lumen_sdf.mha: "type" float32, "grid" (the lumen's), "sign"
///    (no voxel with mask 1 and sdf > 0 or mask 0 and sdf < 0);
///  - surface.vtp: "closed", "manifold", "outward" (check_surface, no self-intersection test);
///    surface_open.vtp: "open" (at least one boundary loop);
///  - centreline.vtp: "inside" (every node in a lumen voxel, or where sdf < half the largest spacing);
///  - wall.vtu: "tetrahedra" (some), "inverted" (none, tet_quality), "regions" (a wall region);
///  - openings.json: "on-surface" (each centre within 0.5 mm of a boundary loop centroid of
///    surface_open.vtp, and its normal within 10 degrees of that loop's);
///  - landmarks.json "readable"; preview.png: "png" (a PNG signature).
/// Reads every file once. Never throws for a bad bundle.
std::vector<BundleIssue> validate_bundle(const std::filesystem::path& dir, Progress* progress = nullptr);

}  // namespace vasculab
