// `vasculab info`, `convert` and `phantom`: thin command-line wrappers over the modeller library.
#include <CLI/CLI.hpp>
#include <array>
#include <cmath>
#include <map>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli_common.h"
#include "vasculab/common/atomic_file.h"
#include "vasculab/common/error.h"
#include "vasculab/common/progress.h"
#include "vasculab/modeller/cli.h"
#include "vasculab/modeller/image_io.h"
#include "vasculab/modeller/mesh_io.h"
#include "vasculab/modeller/mesh_stats.h"
#include "vasculab/modeller/phantom.h"

namespace fs = std::filesystem;
using json = nlohmann::ordered_json;

namespace vasculab {

namespace {

using cli::parse_triplet;
using cli::progress_style;

json vec_json(const Vec3& v) { return json::array({v.x(), v.y(), v.z()}); }

bool is_polydata_with_lines_only(const fs::path& path) {
  const std::string ext = lower_extension(path);
  if (ext != ".vtp" && ext != ".vtk") return false;
  try {
    (void)read_surface(path);
    return false;
  } catch (const InputError&) {
    try {
      (void)read_centreline(path);
      return true;
    } catch (const InputError&) {
      return false;
    }
  }
}

json image_json(const fs::path& path, const AnyImage& image, const ImageReadInfo& info) {
  const ImageGeometry& g = geometry_of(image);
  json j;
  j["path"] = path.string();
  j["kind"] = "image";
  j["format"] = info.format;
  j["dimensions"] = {g.size[0], g.size[1], g.size[2]};
  j["spacing_mm"] = vec_json(g.spacing_mm);
  j["origin_mm"] = vec_json(g.origin_mm);
  json d = json::array();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) d.push_back(g.direction(r, c));
  j["direction"] = d;
  j["pixel_type"] = pixel_type_name(pixel_type_of(image));
  const auto range = value_range(image);
  j["range"] = {range[0], range[1]};
  const Vec3 extent = g.index_to_physical(Vec3(g.size[0] - 1, g.size[1] - 1, g.size[2] - 1));
  j["last_voxel_mm"] = vec_json(extent);
  if (info.dicom) {
    j["modality"] = info.modality;
    j["phi_tags"] = info.phi_tags;
    j["phi_present"] = !info.phi_tags.empty();
    j["series_uid"] = info.series_uid;
    j["series_description"] = info.series_description;
    j["files"] = info.file_count;
  }
  j["notes"] = info.notes;
  return j;
}

json surface_json(const fs::path& path, const SurfaceMesh& mesh) {
  const SurfaceStats s = surface_stats(mesh);
  json j;
  j["path"] = path.string();
  j["kind"] = "surface";
  j["points"] = s.points;
  j["triangles"] = s.triangles;
  j["bounds_mm"] = s.bounds_mm;
  j["closed"] = s.closed;
  j["manifold"] = s.manifold;
  j["boundary_edges"] = s.boundary_edges;
  j["nonmanifold_edges"] = s.nonmanifold_edges;
  j["nonmanifold_vertices"] = s.nonmanifold_vertices;
  j["area_mm2"] = s.area_mm2;
  j["volume_mm3"] = s.volume_mm3;
  j["point_arrays"] = json::array();
  for (const auto& [name, a] : mesh.point_data) j["point_arrays"].push_back(name);
  return j;
}

// a tetrahedral mesh: counts, regions and tagged faces with names, volumes in mm^3
json tet_mesh_json(const fs::path& path, const TetMesh& m) {
  json j;
  j["path"] = path.string();
  j["kind"] = "tetrahedral mesh";
  j["points"] = m.vertices_mm.size();
  j["tetrahedra"] = m.tetrahedra.size();
  std::array<double, 6> bounds{{INFINITY, -INFINITY, INFINITY, -INFINITY, INFINITY, -INFINITY}};
  for (const Vec3& v : m.vertices_mm)
    for (int a = 0; a < 3; ++a) {
      bounds[2 * a] = std::min(bounds[2 * a], v[a]);
      bounds[2 * a + 1] = std::max(bounds[2 * a + 1], v[a]);
    }
  if (m.vertices_mm.empty()) bounds = {{0, 0, 0, 0, 0, 0}};
  j["bounds_mm"] = bounds;
  double total = 0, vmin = INFINITY, vmax = -INFINITY;
  size_t inverted = 0;
  std::map<int32_t, std::pair<size_t, double>> regions;  // label -> (count, volume)
  for (size_t t = 0; t < m.tetrahedra.size(); ++t) {
    const auto& q = m.tetrahedra[t];
    const Vec3& p0 = m.vertices_mm[q[0]];
    const double v = (m.vertices_mm[q[1]] - p0).cross(m.vertices_mm[q[2]] - p0).dot(m.vertices_mm[q[3]] - p0) / 6.0;
    total += v;
    vmin = std::min(vmin, v);
    vmax = std::max(vmax, v);
    if (v <= 0) ++inverted;
    auto& r = regions[m.region.empty() ? 0 : m.region[t]];
    ++r.first;
    r.second += v;
  }
  j["volume_mm3"] = total;
  j["min_tet_volume_mm3"] = m.tetrahedra.empty() ? 0.0 : vmin;
  j["max_tet_volume_mm3"] = m.tetrahedra.empty() ? 0.0 : vmax;
  j["inverted"] = inverted;
  json rj = json::array();
  for (const auto& [label, r] : regions) {
    const auto name = m.region_names.find(label);
    rj.push_back({{"id", label},
                  {"name", name == m.region_names.end() ? "" : name->second},
                  {"tetrahedra", r.first},
                  {"volume_mm3", r.second}});
  }
  j["regions"] = rj;
  std::map<int32_t, std::pair<size_t, double>> tags;  // tag -> (count, area)
  for (size_t f = 0; f < m.faces.size(); ++f) {
    const auto& q = m.faces[f];
    const Vec3& p0 = m.vertices_mm[q[0]];
    auto& t = tags[m.face_tag[f]];
    ++t.first;
    t.second += 0.5 * (m.vertices_mm[q[1]] - p0).cross(m.vertices_mm[q[2]] - p0).norm();
  }
  json fj = json::array();
  for (const auto& [tag, t] : tags) {
    const auto name = m.face_tag_names.find(tag);
    fj.push_back({{"tag", tag},
                  {"name", name == m.face_tag_names.end() ? "" : name->second},
                  {"triangles", t.first},
                  {"area_mm2", t.second}});
  }
  j["faces"] = fj;
  return j;
}

json centreline_json(const fs::path& path, const Centreline& c) {
  json j;
  j["path"] = path.string();
  j["kind"] = "centreline";
  j["nodes"] = c.nodes.size();
  json branches = json::array();
  for (size_t b = 0; b < c.branches.size(); ++b) {
    double rmin = INFINITY, rmax = 0.0;
    for (int32_t n : c.branches[b].nodes) {
      rmin = std::min(rmin, c.nodes[n].radius_mm);
      rmax = std::max(rmax, c.nodes[n].radius_mm);
    }
    branches.push_back({{"name", c.branches[b].name},
                        {"points", c.branches[b].nodes.size()},
                        {"length_mm", c.branch_length_mm(b)},
                        {"radius_mm", {rmin, rmax}}});
  }
  j["branches"] = branches;
  return j;
}

// human-readable rendering of the info json: one "key: value" line each
void print_plain(const json& j) {
  for (const auto& [key, value] : j.items()) {
    if (key == "notes") {
      for (const auto& n : value) std::cout << "note: " << n.get<std::string>() << "\n";
    } else if (key == "regions") {
      for (const auto& r : value)
        std::cout << "region: " << r["id"] << " " << (r["name"].get<std::string>().empty() ? "(unnamed)" : r["name"].get<std::string>())
                  << "  tetrahedra " << r["tetrahedra"] << "  volume " << r["volume_mm3"].get<double>() << " mm3\n";
    } else if (key == "faces") {
      for (const auto& f : value)
        std::cout << "faces: tag " << f["tag"] << " " << (f["name"].get<std::string>().empty() ? "(unnamed)" : f["name"].get<std::string>())
                  << "  triangles " << f["triangles"] << "  area " << f["area_mm2"].get<double>() << " mm2\n";
    } else if (key == "phi_tags") {
      // names only: the values never leave the reader
      std::vector<std::string> names;
      for (const auto& n : value) names.push_back(n.get<std::string>());
      std::string list;
      for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
      std::cout << "patient-identifying tags (names only, values never shown): " << (names.empty() ? "none" : list) << "\n";
    } else if (key == "phi_present") {
      continue;
    } else if (key == "branches") {
      for (const auto& b : value)
        std::cout << "branch: " << b["name"].get<std::string>() << "  points " << b["points"] << "  length "
                  << b["length_mm"].get<double>() << " mm  radius " << b["radius_mm"][0].get<double>() << ".."
                  << b["radius_mm"][1].get<double>() << " mm\n";
    } else {
      std::cout << key << ": " << (value.is_string() ? value.get<std::string>() : value.dump()) << "\n";
    }
  }
}

void add_dicom_options(CLI::App* sub, std::string& series, bool& resample) {
  sub->add_option("--series", series, "DICOM folder with several series: the SeriesInstanceUID to read");
  sub->add_flag("--resample-nonuniform", resample,
                "DICOM: resample a series with missing slices, uneven spacing or gantry tilt onto a regular grid "
                "(linear between slices) instead of refusing it");
}

void register_info(CLI::App& app) {
  struct Args {
    std::string path, series;
    cli::MeshInputArgs mesh;
    bool json = false, resample = false, quiet = false;
  };
  auto args = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand(
      "info", "Describe an image (geometry in LPS mm, pixel type, range; DICOM modality and which "
              "patient-identifying tags are present), a surface mesh (points, triangles, bounds, closed, "
              "manifold, area, volume), a tetrahedral mesh (.vtu/.vtk/.msh: points, tetrahedra, regions with counts and "
              "volumes, tagged faces with names, bounds, total/min/max tetrahedron volume in mm3, and the count of "
              "inverted (volume <= 0) tetrahedra; negatively ordered ones are reordered on read) or a "
              "centreline (branches, lengths, radii).");
  sub->add_option("path", args->path, "image file, DICOM file or folder, mesh or centreline")->required();
  sub->add_flag("--json", args->json, "print JSON instead of text");
  add_dicom_options(sub, args->series, args->resample);
  cli::add_mesh_input_options(sub, args->mesh);
  sub->add_flag("-q,--quiet", args->quiet, "no progress on stderr");
  sub->callback([args] {
    const fs::path path = args->path;
    json j;
    const MeshReadOptions mopt = args->mesh.options();
    if (looks_like_tet_mesh(path)) {
      j = tet_mesh_json(path, read_tet_mesh(path, mopt));
    } else if (looks_like_surface(path) && !is_polydata_with_lines_only(path)) {
      j = surface_json(path, read_surface(path, mopt));
    } else if (is_polydata_with_lines_only(path)) {
      j = centreline_json(path, read_centreline(path, mopt));
    } else {
      Progress progress(progress_style(args->quiet));
      ImageReadOptions opt;
      opt.series_uid = args->series;
      opt.resample_nonuniform = args->resample;
      opt.progress = &progress;
      ImageReadInfo info;
      const AnyImage image = read_image(path, opt, &info);
      j = image_json(path, image, info);
    }
    if (args->json)
      std::cout << j.dump(2) << "\n";
    else
      print_plain(j);
  });
}

void register_convert(CLI::App& app) {
  struct Args {
    std::string in, out, series, type;
    cli::MeshInputArgs mesh;
    bool resample = false, ascii = false, quiet = false;
  };
  auto args = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand(
      "convert", "Convert an image, surface or centreline to another format, chosen by the output's extension. "
                 "Images: .mha .nrrd .nii .nii.gz .vti; surfaces: .stl .obj .ply .vtp .vtk .vtu .off .wrl .vrml .x3d "
                 ".msh; tetrahedral meshes: .vtu .vtk .msh (Gmsh 2.2 ASCII, regions and tagged faces as physical "
                 "groups); centrelines: .vtp .vtk. Binary formats and text with 17 significant digits keep "
                 "coordinates exactly, except .stl and .ply (float32) and ASCII .vtk (11 digits).");
  sub->add_option("input", args->in, "input file or DICOM folder")->required();
  sub->add_option("output", args->out, "output file")->required();
  sub->add_option("--type", args->type, "images: voxel type of the output (uint8, int8, uint16, int16, uint32, "
                                        "int32, float32, float64); values are rounded and clamped");
  add_dicom_options(sub, args->series, args->resample);
  cli::add_mesh_input_options(sub, args->mesh);
  sub->add_flag("--ascii", args->ascii, "meshes: write .stl, .ply or .vtk as ASCII instead of binary");
  sub->add_flag("-q,--quiet", args->quiet, "no progress on stderr");
  sub->callback([args] {
    const fs::path in = args->in, out = args->out;
    const MeshReadOptions mopt = args->mesh.options();
    MeshWriteOptions wopt;
    wopt.ascii = args->ascii;
    if (looks_like_tet_mesh(in)) {
      cli::require_tet_mesh_output(out);
      const TetMesh mesh = read_tet_mesh(in, mopt);
      write_tet_mesh(mesh, out, wopt);
      if (!args->quiet)
        std::cerr << "vasculab: wrote " << out.string() << ": " << mesh.vertices_mm.size() << " points, "
                  << mesh.tetrahedra.size() << " tetrahedra, " << mesh.faces.size() << " tagged faces\n";
    } else if (looks_like_surface(in) && !is_polydata_with_lines_only(in)) {
      cli::require_surface_output(out);
      const SurfaceMesh mesh = read_surface(in, mopt);
      write_surface(mesh, out, wopt);
      if (!args->quiet)
        std::cerr << "vasculab: wrote " << out.string() << ": " << mesh.vertices_mm.size() << " points, "
                  << mesh.triangles.size() << " triangles\n";
    } else if (is_polydata_with_lines_only(in)) {
      write_centreline(read_centreline(in, mopt), out);
    } else {
      require_writable_image_path(out);
      const bool retype = !args->type.empty();
      const PixelType type = retype ? parse_pixel_type(args->type, "--type") : PixelType::Float32;
      Progress progress(progress_style(args->quiet));
      ImageReadOptions opt;
      opt.series_uid = args->series;
      opt.resample_nonuniform = args->resample;
      opt.progress = &progress;
      ImageReadInfo info;
      AnyImage image = read_image(in, opt, &info);
      for (const auto& n : info.notes) std::cerr << "vasculab: note: " << n << "\n";
      if (retype && type != pixel_type_of(image)) image = convert_pixels(image, type);
      write_image(image, out);
    }
  });
}

void register_phantom(CLI::App& app) {
  struct Args {
    std::string out, anatomy = "aorto-iliac", size = "200,200,300", spacing = "1.0";
    double noise = 15.0, psf = 0.6;
    uint64_t seed = 1;
    bool quiet = false;
  };
  auto args = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand(
      "phantom", "Write the built-in synthetic CT angiogram with its ground truth: ct.mha (int16 HU), lumen.mha "
                 "(uint8 mask), centreline.vtp (branches with MaximumInscribedSphereRadius, mm), landmarks.json "
                 "and phantom.json. LPS mm.");
  sub->add_option("--out", args->out, "output folder (created if missing)")->required();
  sub->add_option("--anatomy", args->anatomy, "aorto-iliac (default): abdominal aorta with coeliac, SMA, renals and "
                                              "iliacs; arch: aortic arch with the supra-aortic branches");
  sub->add_option("--size", args->size, "grid size in voxels, X,Y,Z (default 200,200,300)");
  sub->add_option("--spacing", args->spacing, "voxel spacing in mm, one number or X,Y,Z (default 1.0)");
  sub->add_option("--noise", args->noise, "Gaussian noise sigma in HU (default 15)");
  sub->add_option("--psf", args->psf, "partial-volume blur: Gaussian PSF sigma in mm (default 0.6)");
  sub->add_option("--seed", args->seed, "noise seed (default 1)");
  sub->add_flag("-q,--quiet", args->quiet, "no progress on stderr");
  sub->callback([args] {
    PhantomOptions o;
    o.anatomy = args->anatomy;
    const auto size = parse_triplet(args->size, "--size", false);
    for (int a = 0; a < 3; ++a) {
      if (size[a] != std::floor(size[a]) || size[a] < 1)
        throw InputError("--size", "'" + args->size + "' must be three whole numbers >= 1");
      o.size[a] = static_cast<int64_t>(size[a]);
    }
    const auto sp = parse_triplet(args->spacing, "--spacing", true);
    o.spacing_mm = Vec3(sp[0], sp[1], sp[2]);
    o.noise_hu = args->noise;
    o.psf_sigma_mm = args->psf;
    o.seed = args->seed;
    Progress progress(progress_style(args->quiet));
    const Phantom phantom = make_phantom(o, &progress);
    progress.begin("writing phantom");
    write_phantom(phantom, args->out);
    progress.end();
    if (!args->quiet) std::cerr << "vasculab: wrote phantom to " << args->out << "\n";
  });
}

}  // namespace

void register_modeller_commands(CLI::App& app) {
  register_info(app);
  register_convert(app);
  register_phantom(app);
  CLI::App* image = app.add_subcommand("image", "Preprocess volumes: roi, resample, window, morph, measure.");
  image->require_subcommand(1);
  cli::register_image_commands(*image);
  CLI::App* segment = app.add_subcommand(
      "segment", "Segment vessels: threshold, components, fastmarch, vesselness, hierarchical, splines.");
  segment->require_subcommand(1);
  cli::register_segment_basic(*segment);
  cli::register_segment_vesselness(*segment);
  cli::register_segment_manual(*segment);
  CLI::App* edit = app.add_subcommand("edit", "Edit volumes: draw points, lines, splines, meshes and primitives.");
  edit->require_subcommand(1);
  cli::register_edit_commands(*edit);
  cli::register_compare_command(app);
  cli::register_skeleton_commands(app);
  cli::register_centreline_command(app);
  CLI::App* mesh = app.add_subcommand(
      "mesh", "Surfaces and volume meshes: contour, cgal, decimate, collapse, smooth, sinc, normals, check, repair, "
              "delete-cells, clip-ends, cap, tetra.");
  mesh->require_subcommand(1);
  cli::register_mesh_commands(*mesh);
  cli::register_snapshot_command(app);
  cli::register_build_command(app);
  cli::register_bundle_commands(app);
}

}  // namespace vasculab
