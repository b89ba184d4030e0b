// `vasculab centreline -i MASK|POINTS|SURFACE -o CENTRELINE`: the extraction; the group also holds
// info, join and seeds (cli_centreline_tools.cpp).
#include <cmath>
#include <iostream>
#include <optional>
#include <memory>

#include "cli_common.h"
#include "vasculab/common/atomic_file.h"
#include "vasculab/common/error.h"
#include "vasculab/common/progress.h"
#include "vasculab/modeller/centreline.h"
#include "vasculab/modeller/centreline_io.h"
#include "vasculab/modeller/centreline_tools.h"
#include "vasculab/modeller/mesh_io.h"
#include "vasculab/modeller/skeleton.h"
#include "vasculab/modeller/thesis_formats.h"

namespace vasculab::cli {

namespace {

namespace fs = std::filesystem;

struct CentrelineArgs {
  std::string in, out, format, surface, mask, units = "mm", merge_radius = "enclosing";
  MaskArgs mask_args;
  PointArgs root{"root", {}, {}, {}};
  CentrelineOptions options;
  bool keep_small_parts = false, no_recentre = false, from_ras = false, quiet = false;
  double voxel_mm = 0.0;
  std::optional<double> ridge_tolerance;
};

/// a .vtp/.vtk with triangles is a surface; one without is a point set
bool has_triangles(const fs::path& path, const MeshReadOptions& ro) {
  try {
    return !read_surface(path, ro).triangles.empty();
  } catch (const InputError&) {
    return false;
  }
}

void run(const CentrelineArgs& a) {
  if (a.in.empty()) throw InputError("-i", "an input is needed: a mask image, skeletal points or a surface mesh");
  if (a.out.empty()) throw InputError("-o", "an output file is needed (.vtp, .json or .skel)");
  const CentrelineFormat format =
      a.format.empty() ? centreline_format_of(a.out) : parse_centreline_format(a.format, "--format");
  CentrelineOptions o = a.options;
  if (a.ridge_tolerance) {
    if (!(*a.ridge_tolerance >= 0.0) || !std::isfinite(*a.ridge_tolerance))
      throw InputError("--ridge-tolerance", "is " + std::to_string(*a.ridge_tolerance) + "; give a finite tolerance >= 0 mm");
    o.skeleton.tolerance_mm = *a.ridge_tolerance;
  }
  if (a.keep_small_parts) o.graph.drop_small_parts = false;
  if (a.no_recentre) o.recentre = false;
  if (a.merge_radius == "enclosing") o.graph.merge_radius = MergeRadius::Enclosing;
  else if (a.merge_radius == "thesis") o.graph.merge_radius = MergeRadius::Thesis;
  else throw InputError("--merge-radius", "'" + a.merge_radius + "' is not a merge radius; accepted: enclosing, thesis");
  MeshReadOptions ro;
  ro.from_ras = a.from_ras;
  ro.scale_to_mm = units_to_mm(a.units);
  Progress progress(progress_style(a.quiet));

  std::unique_ptr<SurfaceMesh> surface;
  if (!a.surface.empty()) surface = std::make_unique<SurfaceMesh>(read_surface(a.surface, ro));
  const fs::path in(a.in);
  const bool root_by_index = !a.root.index.empty();
  auto set_root = [&](const ImageGeometry* g) {
    if (a.root.lps.empty() && a.root.ras.empty() && a.root.index.empty()) return;
    if (root_by_index && !g) throw InputError("--root-index", "needs an image input; give --root x,y,z (LPS mm) instead");
    const std::vector<Vec3> pts = resolve_points(a.root, g ? *g : ImageGeometry{}, false);
    if (pts.size() != 1) throw InputError("--root", "give one root point, not " + std::to_string(pts.size()));
    o.root_mm = pts.front();
  };

  Centreline c;
  std::string what;
  if (looks_like_image(in)) {
    if (a.from_ras && surface == nullptr)
      throw InputError("--from-ras", "applies to surface and point files; an image carries its own frame");
    const AnyImage image = read_input(in, a.quiet);
    const Image<uint8_t> mask = mask_of(image, a.mask_args);
    set_root(&mask.geometry);
    c = centreline_from_mask(mask, o, surface.get(), &progress);
    what = "mask";
  } else {
    const std::string ext = lower_extension(in);
    const bool vtk_file = ext == ".vtp" || ext == ".vtk";
    if (looks_like_surface(in) && (!vtk_file || has_triangles(in, ro))) {
      const SurfaceMesh mesh = read_surface(in, ro);
      set_root(nullptr);
      c = centreline_from_surface(mesh, o, a.voxel_mm, &progress);
      what = "surface";
    } else {
      SkeletalPoints sk;
      if (vtk_file) {
        sk = from_point_set(read_point_set(in, ro), in.string());
      } else if (ext == ".txt" || ext == ".points") {
        const PointsWithRadii pr = read_points_with_radii_file(in);
        if (pr.radius_mm.empty())
          throw InputError(in.string(), "has positions only; skeletal points need a radius per point (X Y Z R records)");
        sk.points_mm = pr.points_mm;
        sk.radius_mm = pr.radius_mm;
        if (ro.from_ras || ro.scale_to_mm != 1.0)
          for (size_t i = 0; i < sk.points_mm.size(); ++i) {
            if (ro.from_ras) sk.points_mm[i] = Vec3(-sk.points_mm[i].x(), -sk.points_mm[i].y(), sk.points_mm[i].z());
            sk.points_mm[i] *= ro.scale_to_mm;
            sk.radius_mm[i] *= ro.scale_to_mm;
          }
      } else {
        throw InputError(in.string(), "is not an image, a surface (.stl .obj .ply .vtp .vtk) or skeletal points (.vtp, .txt)");
      }
      std::unique_ptr<Image<uint8_t>> mask;
      if (!a.mask.empty()) {
        const AnyImage image = read_input(a.mask, a.quiet);
        mask = std::make_unique<Image<uint8_t>>(mask_of(image, a.mask_args));
      }
      set_root(mask ? &mask->geometry : nullptr);
      c = centreline_from_points(sk, o, mask.get(), surface.get(), &progress);
      what = "points";
    }
  }
  write_centreline_as(c, a.out, format);
  if (!a.quiet) {
    const CentrelineSummary s = summarize_centreline(c);
    std::cerr << "vasculab: centreline of the " << what << ": " << s.branches << " branches, " << s.bifurcations
              << " bifurcations, " << s.endpoints << " ends, " << s.total_length_mm << " mm in all -> " << a.out << "\n";
  }
}

}  // namespace

void register_centreline_command(CLI::App& app) {
  auto a = std::make_shared<CentrelineArgs>();
  CLI::App* sub = app.add_subcommand(
      "centreline",
      "Vessel centrelines with radii from a mask, skeletal points or a surface (-i ... -o ...), and the tools "
      "info, join and seeds. Skeletal points (distance-map maxima) are linked by the minimum spanning tree of "
      "their sphere gaps (d - r1 - r2), merged around bifurcations, pruned of spurs, then every branch is "
      "resampled, smoothed and recentred in the lumen; radii are measured at the final points (distance map, "
      "or the exact distance to --surface). Output LPS mm: .vtp (one polyline per branch, "
      "MaximumInscribedSphereRadius, BranchId, ParentBranchId, Length_mm), .json or .skel (thesis SKELETON).");
  sub->require_subcommand(0, 1);
  sub->add_option("-i,--input", a->in, "mask image (nonzero = lumen), skeletal points (.vtp with radii, .txt X Y Z R) or a lumen surface (.stl .obj .ply .vtp .vtk)");
  sub->add_option("-o,--output", a->out, "centreline file: .vtp, .json or .skel");
  sub->add_option("--format", a->format, "vtp, json or skeleton (default: from the output's extension)");
  add_mask_options(sub, a->mask_args);
  sub->add_option("--thinness", a->options.skeleton.thinness_mm, "skeleton thinness in mm (0 = thick skeleton)")->default_val(0.0);
  sub->add_option("--ridge-tolerance", a->ridge_tolerance,
                  "a voxel is a skeletal point when no neighbour's distance exceeds its own by more than this, mm "
                  "(default 0: the thesis's non-strict local maxima)");
  sub->add_flag("--border-background", a->options.skeleton.border_is_background,
                "treat the outside of the image as background (default: a vessel cut by the border keeps its radius)");
  sub->add_flag("--force-connected", a->options.graph.force_connected,
                "link every part into one tree (default: only overlapping spheres are linked)");
  sub->add_option("--merge-ratio", a->options.graph.merge_ratio,
                  "merge points whose distance/(r1+r2) to a bifurcation is below this (0: no merging)")->default_val(0.5);
  sub->add_option("--merge-radius", a->merge_radius, "radius of a merged point: enclosing ((d+r1+r2)/2, the smallest enclosing sphere) or thesis (r1+r2+d)")
      ->default_val("enclosing");
  sub->add_option("--prune-mm", a->options.graph.prune_mm, "remove end branches shorter than this (mm)")->default_val(2.0);
  sub->add_option("--prune-ratio", a->options.graph.prune_ratio,
                  "... or shorter than this many times their junction's radius")->default_val(1.5);
  sub->add_flag("--keep-small-parts", a->keep_small_parts, "keep parts shorter than the pruning length (specks)");
  sub->add_flag("--allow-loops", a->options.graph.allow_loops, "close loops (e.g. the circle of Willis) instead of a tree");
  sub->add_option("--loop-factor", a->options.graph.loop_factor,
                  "a loop is closed where the tree's path is longer than this many times (d+r1+r2)")->default_val(3.0);
  sub->add_option("--spacing", a->options.spacing_mm,
                  "point spacing along branches in mm (default: the smallest voxel spacing; for a surface also the voxel size unless --voxel-mm)")
      ->default_val(0.0);
  sub->add_option("--smooth", a->options.smooth_iterations, "smoothing passes (0: keep the skeletal positions)")->default_val(10);
  sub->add_flag("--no-recentre", a->no_recentre, "do not move points to their cross-section's centroid");
  add_point_options(sub, a->root, "root of the tree (the nearest node; default: the end with the largest radius)");
  sub->add_option("--surface", a->surface, "lumen surface whose exact distance gives the radii (same frame and units as the input)");
  sub->add_option("--mask", a->mask, "for skeletal-point input: the mask to recentre in and measure radii from");
  sub->add_flag("--from-ras", a->from_ras, "the surface/point files are RAS (VMTK, 3D Slicer): negate x and y");
  sub->add_option("--units", a->units, "units of the surface/point files: mm, cm or m")->default_val("mm");
  sub->add_option("--voxel-mm", a->voxel_mm, "voxel size for a surface input (default: a fifth of the smallest expected radius)")
      ->default_val(0.0);
  add_quiet(sub, a->quiet);
  register_centreline_tools(*sub);
  sub->callback([sub, a] {
    if (!sub->get_subcommands().empty()) return;
    run(*a);
  });
}

}  // namespace vasculab::cli
