// `vasculab centreline info | join | seeds`: thin wrappers over centreline_io.h and centreline_tools.h.
#include <cmath>
#include <iostream>
#include <memory>
#include <optional>

#include "cli_common.h"
#include "vasculab/common/atomic_file.h"
#include "vasculab/common/error.h"
#include "vasculab/modeller/centreline_io.h"
#include "vasculab/modeller/centreline_tools.h"
#include "vasculab/modeller/mesh_io.h"
#include "vasculab/modeller/thesis_formats.h"

namespace fs = std::filesystem;

namespace vasculab::cli {

namespace {

// --from-ras and --units for the centreline files a command reads
struct ReadArgs {
  bool from_ras = false;
  std::string units = "mm";
  MeshReadOptions options() const { return {from_ras, units_to_mm(units)}; }
};

void add_read_options(CLI::App* sub, ReadArgs& a) {
  sub->add_flag("--from-ras", a.from_ras, "the centreline file is RAS (VMTK, 3D Slicer): negate x and y");
  sub->add_option("--units", a.units, "length unit of the centreline file: mm (default), cm or m");
}

void register_info(CLI::App& group) {
  struct Args {
    std::string path;
    bool json = false;
    std::optional<int> branch;
    ReadArgs read;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = group.add_subcommand(
      "info",
      "Print a centreline's branch count, bifurcations (nodes of degree >= 3), endpoints (degree 1), loops, "
      "connected parts, total length and, per branch, its parent, point count, length and radius min/mean/max "
      "(mm). With --branch N: that branch's points (LPS mm), radius and arc length at each point. Reads .vtp/.vtk "
      "(ours or VMTK's), .json and SKELETON (.skel .skeleton .txt). Output on stdout.");
  sub->add_option("file", a->path, "centreline file: .vtp .vtk .json .skel .skeleton .txt")->required();
  sub->add_flag("--json", a->json, "print JSON instead of text");
  sub->add_option("--branch", a->branch, "print this branch's profile (0-based branch id) instead of the summary");
  add_read_options(sub, a->read);
  sub->callback([a] {
    const MeshReadOptions ro = a->read.options();
    const Centreline c = read_centreline_file(a->path, ro);
    if (a->branch) {
      std::cout << (a->json ? format_branch_json(c, *a->branch) : format_branch_text(c, *a->branch));
      return;
    }
    const CentrelineSummary s = summarize_centreline(c);
    std::cout << (a->json ? format_summary_json(s) : format_summary_text(s));
  });
}

void register_join(CLI::App& group) {
  struct Args {
    std::vector<std::string> inputs;
    std::string out, format, root;
    double tolerance = 0.0;
    bool quiet = false;
    ReadArgs read;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = group.add_subcommand(
      "join",
      "Join centrelines extracted from pieces of one volume (e.g. the halves of a mask cut at a slice) into one: "
      "coincident nodes (within 1e-6 mm) are welded and each vessel end is linked to the facing end of another "
      "piece when the two are each other's nearest and within the tolerance (nearest pairs first); an end left "
      "over (a cut through a junction) is linked to the nearest node of another piece within the tolerance. No "
      "link closes a short loop (hairs at the cut). Branches are then rebuilt through the links and numbered "
      "depth-first from the root. Rules: modeller/include/vasculab/modeller/centreline_tools.h. Output LPS mm.");
  sub->add_option("inputs", a->inputs, "two or more centreline files (.vtp .vtk .json .skel .skeleton .txt)")->required();
  sub->add_option("-o,--output", a->out, "joined centreline: .vtp, .json or .skel")->required();
  sub->add_option("--tolerance", a->tolerance,
                  "largest gap between two ends that are linked, mm (default 0: the sum of the two radii, i.e. their spheres overlap)");
  sub->add_option("--root", a->root, "x,y,z (LPS mm): root the tree at the nearest node (default: the widest end)");
  sub->add_option("--format", a->format, "vtp, json or skeleton (default: from the output's extension)");
  add_read_options(sub, a->read);
  add_quiet(sub, a->quiet);
  sub->callback([a] {
    // option checks before any reading
    if (a->inputs.size() < 2)
      throw InputError("inputs", "join needs at least two centreline files; got " + std::to_string(a->inputs.size()));
    if (!std::isfinite(a->tolerance) || a->tolerance < 0)
      throw InputError("--tolerance", "the tolerance must be a finite distance >= 0 mm (0: the sum of the two radii)");
    const CentrelineFormat format =
        a->format.empty() ? centreline_format_of(a->out) : parse_centreline_format(a->format, "--format");
    std::optional<Vec3> root;
    if (!a->root.empty()) {
      const auto t = parse_triplet(a->root, "--root", false);
      root = Vec3(t[0], t[1], t[2]);
    }
    const MeshReadOptions ro = a->read.options();
    std::vector<Centreline> pieces;
    for (const auto& p : a->inputs) pieces.push_back(read_centreline_file(p, ro));
    const Centreline joined = join_centrelines(pieces, a->tolerance, root ? &*root : nullptr);
    write_centreline_as(joined, a->out, format);
    if (!a->quiet) {
      size_t before = 0;
      for (const auto& p : pieces) before += summarize_centreline(p).parts;
      const CentrelineSummary s = summarize_centreline(joined);
      std::cerr << "vasculab: centreline join: " << pieces.size() << " pieces (" << before << " parts) -> "
                << s.parts << (s.parts == 1 ? " part, " : " parts, ") << s.branches << " branches, "
                << s.bifurcations << " bifurcations, " << s.total_length_mm << " mm -> " << a->out << "\n";
    }
  });
}

void register_seeds(CLI::App& group) {
  struct Args {
    std::string in, out;
    double spacing = 5.0;
    int branch = -1;
    std::optional<double> inset, margin;
    bool quiet = false, no_exterior = false;
    ReadArgs read;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = group.add_subcommand(
      "seeds",
      "Write segmentation seeds along a centreline: points every --spacing mm of arc length along each branch "
      "(or one), skipping --inset at each branch end (a branch too short for it gives its midpoint). The output's "
      "extension picks the format: .txt a thesis SEEDS file (one 'VIEW 3d': the seeds as interior marks plus, "
      "unless --no-exterior, exterior marks beside the vessel at the local radius + --exterior-margin, outside "
      "every vessel; for segment hierarchical --marks), .points a thesis POINTS file (segment hierarchical "
      "--skeleton, segment fastmarch --seeds), .vtp a VTK point set. LPS mm.");
  sub->add_option("-i,--input", a->in, "centreline file (.vtp .vtk .json .skel .skeleton .txt)")->required();
  sub->add_option("-o,--output", a->out, "seed file: .txt (SEEDS), .points (POINTS) or .vtp (point set)")->required();
  sub->add_option("--spacing", a->spacing, "distance between seeds along a branch, mm (> 0; default 5)");
  sub->add_option("--branch", a->branch, "only this branch (0-based id; default: every branch)");
  sub->add_option("--inset", a->inset, "length skipped at each branch end, mm (>= 0; default: the end's radius)");
  sub->add_flag("--no-exterior", a->no_exterior, ".txt: interior marks only");
  sub->add_option("--exterior-margin", a->margin,
                  ".txt: exterior marks lie this far outside the vessel's radius, mm (> 0; default: the local radius)");
  add_read_options(sub, a->read);
  add_quiet(sub, a->quiet);
  sub->callback([a] {
    if (!(a->spacing > 0) || !std::isfinite(a->spacing))
      throw InputError("--spacing", "the seed spacing must be a finite distance > 0 mm");
    if (a->inset && (!(*a->inset >= 0) || !std::isfinite(*a->inset)))
      throw InputError("--inset", "the inset must be a finite distance >= 0 mm");
    if (a->margin && (!(*a->margin > 0) || !std::isfinite(*a->margin)))
      throw InputError("--exterior-margin", "the margin must be a finite distance > 0 mm");
    if (a->branch < -1) throw InputError("--branch", "the branch id must be >= 0; got " + std::to_string(a->branch));
    const std::string ext = lower_extension(a->out);
    if (ext != ".txt" && ext != ".points" && ext != ".vtp")
      throw InputError(a->out, "cannot tell the seed format from the extension '" + ext +
                                   "'; accepted: .txt (SEEDS), .points (POINTS), .vtp (point set)");
    const Centreline c = read_centreline_file(a->in, a->read.options());
    const double inset = a->inset ? *a->inset : -1.0;
    const std::vector<Vec3> seeds = centreline_seed_points(c, a->spacing, a->branch, inset);
    if (seeds.empty()) throw InputError(a->in, "has no branches to place seeds on");
    size_t exterior = 0;
    if (ext == ".txt") {
      SeedFile f;
      SeedView v;
      v.axis = -1;
      v.points_mm = seeds;
      v.interior.assign(seeds.size(), 1);
      if (!a->no_exterior) {
        const std::vector<Vec3> out = centreline_exterior_points(c, a->spacing, a->branch, inset, a->margin ? *a->margin : -1.0);
        v.points_mm.insert(v.points_mm.end(), out.begin(), out.end());
        v.interior.insert(v.interior.end(), out.size(), 0);
        exterior = out.size();
      }
      f.views.push_back(std::move(v));
      write_seed_file(a->out, f);
    } else if (ext == ".points") {
      write_points_file(a->out, seeds);
    } else {
      PointSet ps;
      ps.points_mm = seeds;
      write_point_set(ps, a->out);
    }
    if (!a->quiet)
      std::cerr << "vasculab: centreline seeds: " << seeds.size() << " seeds"
                << (exterior ? " and " + std::to_string(exterior) + " exterior marks" : std::string()) << " -> " << a->out
                << "\n";
  });
}

}  // namespace

void register_centreline_tools(CLI::App& centreline) {
  register_info(centreline);
  register_join(centreline);
  register_seeds(centreline);
}

}  // namespace vasculab::cli
