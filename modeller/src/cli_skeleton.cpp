// `vasculab skeleton` (skeletal points of a mask) and `vasculab reconstruct` (a lumen mask from
// skeletal spheres or a centreline): thin command-line wrappers over skeleton.h and reconstruct.h.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>

#include "cli_common.h"
#include "vasculab/common/atomic_file.h"
#include "vasculab/common/error.h"
#include "vasculab/common/progress.h"
#include "vasculab/modeller/centreline_io.h"
#include "vasculab/modeller/mesh_io.h"
#include "vasculab/modeller/preprocess.h"
#include "vasculab/modeller/reconstruct.h"
#include "vasculab/modeller/skeleton.h"
#include "vasculab/modeller/thesis_formats.h"

namespace fs = std::filesystem;

namespace vasculab {
namespace detail {
// vtk_points.cpp: whether a .vtp/.vtk polydata has line cells (a centreline rather than points)
bool polydata_has_lines(const fs::path& path);
}  // namespace detail

namespace cli {

namespace {

std::string mm(double v) {
  std::ostringstream s;
  s.precision(4);
  s << v;
  return s.str();
}

// the first meaningful token of a text file (comments and blank lines skipped)
std::string first_token(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path.string(), "cannot open the file for reading");
  std::string line;
  while (std::getline(in, line)) {
    const size_t hash = line.find('#');
    if (hash != std::string::npos) line.resize(hash);
    std::istringstream ls(line);
    std::string tok;
    if (ls >> tok) return tok.substr(0, tok.find(','));
  }
  return "";
}

void register_skeleton(CLI::App& app) {
  struct Args {
    std::string in, out;
    double thinness = 0.0;
    double tolerance = 0.0;
    bool border_background = false, quiet = false;
    MaskArgs mask;
  };
  auto args = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand(
      "skeleton",
      "Skeletal points of a mask (the thesis's Skeletonisation Tool): inside voxels whose exact Euclidean distance "
      "to the background (mm, anisotropic spacing) is a non-strict local maximum over their 26 neighbours, each "
      "with that distance as its radius. Output by extension: .vtp (points with a MaximumInscribedSphereRadius "
      "array) or .txt (the thesis's POINTS format, x y z radius per point). LPS mm.");
  sub->add_option("-i,--input", args->in, "mask image (any readable format; nonzero = inside unless --below/--above)")
      ->required();
  sub->add_option("-o,--output", args->out, "skeletal points: .vtp or .txt (POINTS with radii)")->required();
  sub->add_option("--ridge-tolerance", args->tolerance,
                  "mm, >= 0 (default 0: the thesis's non-strict local maxima): a voxel still counts when no neighbour's "
                  "distance exceeds its own by more than this (keeps the ridge of tapering vessels)");
  sub->add_option("--thinness", args->thinness,
                  "mm, >= 0 (default 0: every local maximum, a thick skeleton): drop a point when its radius minus "
                  "this is below the mean distance of its 26 neighbours (its sphere is likely covered by theirs)");
  sub->add_flag("--border-background", args->border_background,
                "treat the outside of the image as background (default: as inside, so vessels cut by the image "
                "border keep their radius up to the border)");
  add_mask_options(sub, args->mask);
  add_quiet(sub, args->quiet);
  sub->callback([args] {
    if (!std::isfinite(args->thinness) || args->thinness < 0)
      throw InputError("--thinness", "is " + mm(args->thinness) + "; give a finite thinness >= 0 mm");
    const fs::path out = args->out;
    const std::string ext = lower_extension(out);
    if (ext != ".vtp" && ext != ".txt")
      throw InputError(out.string(), "unknown output extension '" + ext +
                                         "'; accepted: .vtp (point set with radii) or .txt (POINTS with radii)");
    Image<uint8_t> mask;
    {
      const AnyImage image = read_input(args->in, args->quiet);
      mask = mask_of(image, args->mask);
    }  // the input volume is freed before the distance transform
    Progress progress(progress_style(args->quiet));
    SkeletonOptions o;
    o.thinness_mm = args->thinness;
    o.tolerance_mm = args->tolerance;
    o.border_is_background = args->border_background;
    SkeletalPoints sp;
    try {
      sp = skeletal_points(mask, o, &progress);
    } catch (const InputError& e) {
      if (e.subject() == "mask") throw InputError(args->in, e.detail());
      throw;
    }
    if (ext == ".vtp") {
      write_point_set(to_point_set(sp), out);
    } else {
      PointsWithRadii p;
      p.points_mm = std::move(sp.points_mm);
      p.radius_mm = sp.radius_mm;
      write_points_with_radii_file(out, p);
    }
    if (!args->quiet) {
      const auto [lo, hi] = std::minmax_element(sp.radius_mm.begin(), sp.radius_mm.end());
      std::cerr << "vasculab: skeleton: " << sp.radius_mm.size() << " points, radius "
                << (sp.radius_mm.empty() ? "-" : mm(*lo) + ".." + mm(*hi)) << " mm\n";
    }
  });
}

// what `reconstruct -i` read: spheres or a centreline
struct ReconstructInput {
  bool is_centreline = false;
  std::vector<Vec3> centres_mm;
  std::vector<double> radii_mm;
  Centreline centreline;
};

ReconstructInput read_reconstruct_input(const fs::path& path) {
  ReconstructInput in;
  const std::string ext = lower_extension(path);
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError(path.string(), "no such file");
  if (ext == ".vtp" || ext == ".vtk") {
    in.is_centreline = detail::polydata_has_lines(path);
    if (!in.is_centreline) {
      SkeletalPoints sp = from_point_set(read_point_set(path), path.string());
      in.centres_mm = std::move(sp.points_mm);
      in.radii_mm = std::move(sp.radius_mm);
    }
  } else if (ext == ".txt" && first_token(path) == "POINTS") {
    PointsWithRadii p = read_points_with_radii_file(path);
    if (p.points_mm.empty()) throw InputError(path.string(), "has no point");
    if (p.radius_mm.empty())
      throw InputError(path.string(), "the POINTS file has no radii; reconstruction needs 'x y z radius' records "
                                      "(as `vasculab skeleton -o POINTS.txt` writes)");
    in.centres_mm = std::move(p.points_mm);
    in.radii_mm = std::move(p.radius_mm);
  } else if (ext == ".txt" || ext == ".json" || ext == ".skel" || ext == ".skeleton") {
    in.is_centreline = true;
  } else {
    throw InputError(path.string(), "unknown input extension '" + ext +
                                        "'; accepted: skeletal points (.vtp with a radius array, .txt POINTS with "
                                        "radii) or a centreline (.vtp/.vtk polylines, .json, .skel)");
  }
  if (in.is_centreline) {
    in.centreline = read_centreline_file(path);
    if (in.centreline.nodes.empty()) throw InputError(path.string(), "the centreline has no node");
  }
  return in;
}

void register_reconstruct(CLI::App& app) {
  struct Args {
    std::string in, out, like, spacing;
    std::optional<double> margin, close;
    int value = 1;
    bool quiet = false;
  };
  auto args = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand(
      "reconstruct",
      "Reconstruct a lumen mask from skeletal points (the union of their spheres: a voxel is inside when its centre "
      "is strictly inside a sphere) or from a centreline (the union of round cones, the convex hulls of the two end "
      "spheres of each edge), on the grid of a reference image or on a grid of the given spacing around the "
      "spheres; optionally closed with a ball to merge the spheres into a smooth lumen. LPS mm.");
  sub->add_option("-i,--input", args->in,
                  "skeletal points (.vtp with MaximumInscribedSphereRadius or Radius, .txt POINTS with radii) or a "
                  "centreline (.vtp/.vtk with polylines, .json, .skel)")
      ->required();
  sub->add_option("-o,--output", args->out, "output mask (.mha .nrrd .nii .nii.gz .vti), uint8")->required();
  sub->add_option("--like", args->like, "reference image: the output takes its grid (size, spacing, origin, direction)");
  sub->add_option("--spacing", args->spacing,
                  "output spacing in mm, one number or X,Y,Z: a grid with identity direction around every sphere");
  sub->add_option("--margin", args->margin,
                  "with --spacing: mm added around the spheres on each side (default: 2 voxels of the largest spacing)");
  sub->add_option("--close-mm", args->close, "close the result with a ball of this radius (mm, > 0)");
  sub->add_option("--value", args->value, "value of inside voxels, 1..255 (default 1)");
  add_quiet(sub, args->quiet);
  sub->callback([args] {
    if (args->like.empty() == args->spacing.empty())
      throw InputError("--like", "give exactly one of --like IMAGE (its grid) and --spacing MM[,MM,MM] (a grid around "
                                 "the spheres)");
    if (args->margin && !args->like.empty())
      throw InputError("--margin", "applies to --spacing only; the grid of --like is used as it is");
    if (args->close && (!std::isfinite(*args->close) || !(*args->close > 0)))
      throw InputError("--close-mm", "is " + mm(*args->close) + "; give a closing radius > 0 mm");
    if (args->value < 1 || args->value > 255)
      throw InputError("--value", std::to_string(args->value) + " is out of range; accepted: 1..255");
    std::optional<Vec3> spacing;
    if (!args->spacing.empty()) {
      const auto s = parse_triplet(args->spacing, "--spacing", true);
      spacing = Vec3(s[0], s[1], s[2]);
    }
    const ReconstructInput in = read_reconstruct_input(args->in);

    ImageGeometry g;
    if (!args->like.empty()) {
      g = geometry_of(read_input(args->like, true));
    } else {
      std::vector<Vec3> c = in.centres_mm;
      std::vector<double> r = in.radii_mm;
      if (in.is_centreline) {
        c.clear();
        r.clear();
        const double floor_mm = spacing->minCoeff();  // radius-0 nodes still get a voxel of room
        for (const auto& n : in.centreline.nodes) {
          c.push_back(n.position_mm);
          r.push_back(std::max(n.radius_mm, floor_mm));
        }
      }
      const double margin = args->margin ? *args->margin : 2.0 * spacing->maxCoeff();
      g = grid_around_spheres(c, r, *spacing, margin);
    }

    Progress progress(progress_style(args->quiet));
    Image<uint8_t> mask = in.is_centreline ? draw_centreline_tubes(g, in.centreline, &progress)
                                           : draw_spheres(g, in.centres_mm, in.radii_mm, &progress);
    if (args->close) {
      MorphOptions m;
      m.op = MorphOp::Close;
      m.radius_mm = *args->close;
      m.progress = &progress;
      mask = morph(mask, m);
    }
    size_t inside = 0;
    for (uint8_t v : mask.voxels) inside += v != 0;
    write_mask(mask, args->out, args->value);
    if (!args->quiet)
      std::cerr << "vasculab: reconstruct: " << (in.is_centreline ? in.centreline.edges.size() : in.centres_mm.size())
                << (in.is_centreline ? " centreline edges" : " spheres") << " -> " << inside << " inside voxels on a "
                << g.size[0] << "x" << g.size[1] << "x" << g.size[2] << " grid\n";
  });
}

}  // namespace

void register_skeleton_commands(CLI::App& app) {
  register_skeleton(app);
  register_reconstruct(app);
}

}  // namespace cli
}  // namespace vasculab
