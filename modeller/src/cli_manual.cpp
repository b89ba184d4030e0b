// `vasculab segment splines`, `segment hierarchical` and `edit draw`: manual delineation, marks-driven
// hierarchical segmentation and drawing geometry into volumes.
#include <iostream>
#include <memory>
#include <sstream>

#include "cli_common.h"
#include "vasculab/common/error.h"
#include "vasculab/modeller/draw.h"
#include "vasculab/modeller/hierarchical.h"
#include "vasculab/modeller/mesh_io.h"
#include "vasculab/modeller/thesis_formats.h"

namespace fs = std::filesystem;

namespace vasculab::cli {

namespace {

int parse_axis_name(const std::string& name, const std::string& option) {
  if (name == "axial") return 2;
  if (name == "coronal") return 1;
  if (name == "sagittal") return 0;
  throw InputError(option, "'" + name + "' is not an orientation; accepted: axial (index axis k), coronal (j), sagittal (i)");
}

int byte_value(int v, const std::string& option) {
  if (v < 0 || v > 255) throw InputError(option, std::to_string(v) + " is out of range; accepted: 0..255");
  return v;
}

void register_splines(CLI::App& group) {
  struct Args {
    std::string in, out, splines;
    int foreground = 1, background = 0;
    bool quiet = false;
  };
  auto args = std::make_shared<Args>();
  CLI::App* sub = group.add_subcommand(
      "splines", "Manual delineation: fill the closed splines of a SPLINES file (LPS mm; see modeller/FORMATS.md), each "
                 "drawn on one sagittal, coronal or axial slice of the input image, into a uint8 mask on the image's "
                 "grid. The slice of each spline is found from its control points; a spline whose points do not "
                 "share one slice is refused.");
  sub->add_option("-i,--input", args->in, "image giving the grid")->required();
  sub->add_option("--splines", args->splines, "SPLINES file (closed splines, flag 1)")->required();
  sub->add_option("-o,--output", args->out, "output mask (uint8)")->required();
  sub->add_option("--foreground", args->foreground, "value inside the splines, 0..255 (default 1)");
  sub->add_option("--background", args->background, "value elsewhere, 0..255 (default 0)");
  add_quiet(sub, args->quiet);
  sub->callback([args] {
    const int fg = byte_value(args->foreground, "--foreground"), bg = byte_value(args->background, "--background");
    const auto splines = read_splines_file(args->splines);
    if (splines.empty()) throw InputError(args->splines, "holds no splines");
    const AnyImage image = read_input(args->in, args->quiet);
    const SplineFill f = fill_closed_splines(geometry_of(image), splines, args->splines);
    Image<uint8_t> out(f.mask.geometry);
    for (size_t n = 0; n < out.voxels.size(); ++n) out.voxels[n] = static_cast<uint8_t>(f.mask.voxels[n] ? fg : bg);
    write_image(out, args->out);
    if (!args->quiet)
      for (size_t s = 0; s < f.slices.size(); ++s)
        std::cerr << "vasculab: spline " << s + 1 << ": " << view_axis_name(static_cast<int>(f.slices[s][0])) << " slice "
                  << f.slices[s][1] << "\n";
  });
}

void register_hierarchical(CLI::App& group) {
  struct Args {
    std::string in, out, mode, axis = "axial", marks, skeleton, axes;
    int64_t slice = -1;
    int value = 1;
    bool quiet = false;
  };
  auto args = std::make_shared<Args>();
  CLI::App* sub = group.add_subcommand(
      "hierarchical",
      "Griffin's hierarchical segmentation as the thesis adapts it: every voxel starts as a region; adjacent regions "
      "merge in rounds when their edge is the weakest of both (edge strength |dI|*atan(|dI|/|L|), dI the difference "
      "of region mean intensities, L the mean of the two regions' mean Laplacians, intensity/mm^2); regions whose "
      "marks conflict never merge; regions holding interior marks are the foreground. Marks: a seed file (--marks, "
      "LPS mm, flag 1 interior / 0 exterior, see modeller/FORMATS.md) and skeletal points as interior marks "
      "(--skeleton). Output: uint8 mask (2.5d with several --axes: how many of them call the voxel interior).");
  sub->add_option("-i,--input", args->in, "image to segment")->required();
  sub->add_option("-o,--output", args->out, "output mask (uint8)")->required();
  sub->add_option("--mode", args->mode,
                  "2d: one slice (--axis, --slice), from the marks lying in it; 3d: the whole volume from every "
                  "mark; 2.5d: the seed file's slice views in 2-D, then every slice along --axes from where it "
                  "crosses their results")
      ->required();
  sub->add_option("--axis", args->axis, "2d: slice orientation, axial (index axis k, default), coronal (j) or sagittal (i)");
  sub->add_option("--slice", args->slice, "2d: slice index K along --axis (0-based)");
  sub->add_option("--axes", args->axes,
                  "2.5d: orientations to extend along, comma-separated from axial, coronal, sagittal (default: those "
                  "no view of the seed file uses; all three when the views use every one)");
  sub->add_option("--marks", args->marks, "seed file of interior/exterior marks (LPS mm)");
  sub->add_option("--skeleton", args->skeleton, "POINTS file of skeletal points, loaded as interior marks (LPS mm)");
  sub->add_option("--value", args->value, "value inside the mask, 1..255 (default 1; not with several --axes)");
  add_quiet(sub, args->quiet);
  sub->callback([args] {
    if (args->marks.empty() && args->skeleton.empty())
      throw InputError("--marks", "no marks given; give a seed file with --marks (and optionally --skeleton)");
    SeedFile seeds;
    if (!args->marks.empty()) seeds = read_seed_file(args->marks);
    std::vector<Mark> skeleton;
    if (!args->skeleton.empty()) skeleton = marks_from_points(read_points_file(args->skeleton), true, args->skeleton);
    if (args->mode != "2d" && args->mode != "3d" && args->mode != "2.5d")
      throw InputError("--mode", "'" + args->mode + "'; accepted: 2d, 3d, 2.5d");
    const int axis = parse_axis_name(args->axis, "--axis");
    std::array<bool, 3> axes{{false, false, false}};
    if (!args->axes.empty()) {
      if (args->mode != "2.5d") throw InputError("--axes", "only 2.5d extends along axes; use --axis for 2d");
      std::stringstream ss(args->axes);
      std::string item;
      while (std::getline(ss, item, ',')) axes[static_cast<size_t>(parse_axis_name(item, "--axes"))] = true;
    }
    if (args->mode == "2d" && args->slice < 0) throw InputError("--slice", "2d needs --slice K (a slice index >= 0)");
    if (args->mode != "2d" && args->slice >= 0) throw InputError("--slice", "only 2d takes --slice");
    if (args->value < 1 || args->value > 255) throw InputError("--value", std::to_string(args->value) + "; accepted: 1..255");
    const Image<float> image = to_float(read_input(args->in, args->quiet));
    Progress progress(progress_style(args->quiet));
    std::vector<Mark> all = marks_from_seeds(seeds, args->marks);
    all.insert(all.end(), skeleton.begin(), skeleton.end());
    if (args->mode == "2d") {
      write_mask(hierarchical_segment_2d(image, axis, args->slice, all), args->out, args->value);
    } else if (args->mode == "3d") {
      write_mask(hierarchical_segment_3d(image, all, &progress), args->out, args->value);
    } else {
      // 3d views of the seed file join the skeleton as free marks
      std::vector<Mark> extra = skeleton;
      SeedFile free_views;
      for (const SeedView& v : seeds.views)
        if (v.axis < 0) free_views.views.push_back(v);
      const auto free_marks = marks_from_seeds(free_views, args->marks);
      extra.insert(extra.end(), free_marks.begin(), free_marks.end());
      const std::array<bool, 3> chosen = default_extension_axes(seeds, axes);
      const int n = chosen[0] + chosen[1] + chosen[2];
      if (n > 1 && args->value != 1)
        throw InputError("--value", "with several --axes the output counts agreeing axes (0.." + std::to_string(n) +
                                        "); --value applies to one axis only");
      Image<uint8_t> out = hierarchical_segment_25d(image, seeds, args->marks, extra, chosen, &progress);
      if (n == 1)
        write_mask(out, args->out, args->value);
      else
        write_image(out, args->out);
      if (!args->quiet) {
        std::cerr << "vasculab: extended along";
        for (int a = 2; a >= 0; --a)
          if (chosen[static_cast<size_t>(a)]) std::cerr << " " << view_axis_name(a);
        std::cerr << "\n";
      }
    }
  });
}

void register_draw(CLI::App& group) {
  struct Args {
    std::string in, like, out, type, points, lines, splines, mesh, ray_axes = "x,y,z";
    std::vector<std::string> boxes, spheres, half_spaces;
    PointArgs point{"point", {}, {}, {}};
    double value = 1.0, subdivide_length = 1.0;
    int subdivide_count = 0;
    bool fill = false, outline = false, from_ras = false, quiet = false;
  };
  auto args = std::make_shared<Args>();
  CLI::App* sub = group.add_subcommand(
      "draw",
      "Voxelise geometry into an image with --value (the thesis's vtkPolyVoxelFilter and its Points, Lines, Splines, "
      "Objects, Planes, Spheres and Boxes tools): points, polylines (values interpolated along a line when the LINES "
      "file carries them), splines (centripetal Catmull-Rom, open or closed), closed meshes (surface, or filled with "
      "--fill) and boxes, spheres and half-spaces (filled, or --outline). Drawn onto a copy of -i IN or onto a blank "
      "image (0) on the grid of --like IMAGE. All coordinates LPS mm. Order: mesh, primitives, splines, lines, points "
      "(later ones overwrite earlier ones).");
  sub->add_option("-i,--input", args->in, "image to draw on (a copy is written)");
  sub->add_option("--like", args->like, "draw on a blank image (0) with this image's grid instead");
  sub->add_option("-o,--output", args->out, "output image")->required();
  sub->add_option("--value", args->value, "drawn value (default 1)");
  sub->add_option("--type", args->type,
                  "output voxel type (uint8, int8, uint16, int16, uint32, int32, float32, float64; default: the "
                  "input's with -i, uint8 with --like); values are rounded and clamped");
  sub->add_option("--points", args->points, "POINTS file (LPS mm): the voxel nearest each point");
  add_point_options(sub, args->point, "a point to draw");
  sub->add_option("--lines", args->lines,
                  "LINES file (LPS mm): polylines sampled every half of the smallest spacing; per-point values in "
                  "the file are interpolated along each line, else --value");
  sub->add_option("--splines", args->splines, "SPLINES file (LPS mm): open or closed splines through the control points");
  sub->add_option("--subdivide-length", args->subdivide_length, "splines: segment length in mm (default 1)");
  sub->add_option("--subdivide-count", args->subdivide_count, "splines: number of segments per spline instead of a length");
  sub->add_option("--mesh", args->mesh, "closed triangle surface (.stl .obj .ply .vtp .vtk), LPS mm");
  sub->add_flag("--from-ras", args->from_ras, "mesh: the file is RAS (VMTK, Slicer); negate x and y");
  sub->add_flag("--fill", args->fill,
                "mesh: fill the inside (ray parity; inside when more than half of the --ray-axes agree) instead of "
                "drawing only the surface (default)");
  sub->add_option("--ray-axes", args->ray_axes,
                  "mesh: index axes to cast rays along, comma-separated from x, y, z (= i, j, k; default x,y,z)");
  sub->add_option("--box", args->boxes, "box x0,y0,z0,x1,y1,z1 (LPS mm, lower then upper corner; repeatable)");
  sub->add_option("--sphere", args->spheres, "sphere x,y,z,r (centre LPS mm, radius mm; repeatable)");
  sub->add_option("--half-space", args->half_spaces,
                  "half-space x,y,z,nx,ny,nz: the side of the plane through x,y,z (LPS mm) that the normal points to "
                  "(repeatable)");
  sub->add_flag("--outline", args->outline, "primitives: only a one-voxel-thick surface instead of the filled shape");
  add_quiet(sub, args->quiet);
  sub->callback([args] {
    if (args->in.empty() == args->like.empty())
      throw InputError("-i", "give exactly one of -i IN (draw on a copy) and --like IMAGE (draw on a blank image)");
    SplineSampling sampling;
    if (args->subdivide_count < 0) throw InputError("--subdivide-count", "must be > 0");
    if (args->subdivide_count > 0) sampling.segment_count = args->subdivide_count;
    if (!(args->subdivide_length > 0.0))
      throw InputError("--subdivide-length", "must be > 0 mm; got " + std::to_string(args->subdivide_length));
    sampling.segment_length_mm = args->subdivide_length;
    MeshDrawOptions mopt;
    mopt.fill = args->fill;
    {
      mopt.ray_axes = {{false, false, false}};
      std::stringstream ss(args->ray_axes);
      std::string item;
      while (std::getline(ss, item, ',')) {
        if (item == "x" || item == "i") mopt.ray_axes[0] = true;
        else if (item == "y" || item == "j") mopt.ray_axes[1] = true;
        else if (item == "z" || item == "k") mopt.ray_axes[2] = true;
        else throw InputError("--ray-axes", "'" + item + "' is not an axis; accepted: x, y, z (index axes i, j, k)");
      }
    }
    // read every geometry before the image so that file errors come first and fast
    const auto points = args->points.empty() ? std::vector<Vec3>{} : read_points_file(args->points);
    const auto lines = args->lines.empty() ? std::vector<ThesisCurve>{} : read_lines_file(args->lines);
    const auto splines = args->splines.empty() ? std::vector<ThesisCurve>{} : read_splines_file(args->splines);
    SurfaceMesh mesh;
    if (!args->mesh.empty()) mesh = read_surface(args->mesh, MeshReadOptions{args->from_ras, 1.0});
    const AnyImage source = read_input(args->in.empty() ? args->like : args->in, args->quiet);
    const ImageGeometry& g = geometry_of(source);
    const PixelType type = !args->type.empty() ? parse_pixel_type(args->type, "--type")
                                                 : (args->in.empty() ? PixelType::UInt8 : pixel_type_of(source));
    Image<float> img = args->in.empty() ? Image<float>(g, 0.0f) : to_float(source);
    const std::vector<Vec3> cli_points = resolve_points(args->point, g);
    bool anything = !points.empty() || !lines.empty() || !splines.empty() || !args->mesh.empty() || !cli_points.empty() ||
                    !args->boxes.empty() || !args->spheres.empty() || !args->half_spaces.empty();
    if (!anything)
      throw InputError("edit draw", "nothing to draw; give --points, --point, --lines, --splines, --mesh, --box, "
                                    "--sphere or --half-space");
    Progress progress(progress_style(args->quiet));
    const double v = args->value;
    if (!args->mesh.empty()) paint(img, mesh_mask(g, mesh, mopt, &progress), v);
    for (const auto& b : args->boxes) {
      const auto n = parse_numbers(b, "--box", 6);
      paint(img, box_mask(g, Vec3(n[0], n[1], n[2]), Vec3(n[3], n[4], n[5]), args->outline), v);
    }
    for (const auto& s : args->spheres) {
      const auto n = parse_numbers(s, "--sphere", 4);
      paint(img, sphere_mask(g, Vec3(n[0], n[1], n[2]), n[3], args->outline), v);
    }
    for (const auto& h : args->half_spaces) {
      const auto n = parse_numbers(h, "--half-space", 6);
      paint(img, half_space_mask(g, Vec3(n[0], n[1], n[2]), Vec3(n[3], n[4], n[5]), args->outline), v);
    }
    for (const ThesisCurve& s : splines) {
      std::vector<Vec3> pts;
      try {
        pts = sample_spline(s.points_mm, s.closed, sampling);
      } catch (const InputError& e) {
        throw InputError(args->splines + ":" + std::to_string(s.source_line), e.detail());
      }
      draw_polyline(img, pts, {}, v, s.closed);
    }
    for (const ThesisCurve& l : lines) draw_polyline(img, l.points_mm, l.values, v, false);
    draw_points(img, points, v);
    draw_points(img, cli_points, v);
    AnyImage out = img;
    if (type != PixelType::Float32) out = convert_pixels(out, type);
    write_image(out, args->out);
  });
}

}  // namespace

void register_segment_manual(CLI::App& segment_group) {
  register_hierarchical(segment_group);
  register_splines(segment_group);
}

void register_edit_commands(CLI::App& edit_group) { register_draw(edit_group); }

}  // namespace vasculab::cli
