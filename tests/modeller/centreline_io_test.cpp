// Centreline files: VTP/VTK (vtk_io.cpp), JSON and SKELETON (centreline_io.cpp).
#include "vasculab/modeller/centreline_io.h"

#include <gtest/gtest.h>

#include "expect_input_error.h"

#include <cmath>
#include <fstream>
#include <sstream>

#include "test_support.h"
#include "vasculab/common/error.h"
#include "vasculab/modeller/centreline_graph.h"
#include "vasculab/modeller/mesh_io.h"

using namespace vasculab;
namespace fs = std::filesystem;

namespace {

using Nodes = std::vector<int32_t>;

// a Y with awkward numbers (exact round trips) and a loop-free tree: trunk 0-1-2, arms 2-3-4, 2-5
Centreline y_centreline() {
  CentrelineGraph g;
  const double third = 1.0 / 3.0;
  g.nodes = {{Vec3(0.1, -0.2, 0.3), 10.0 + third}, {Vec3(0, 0, -5), 9.25}, {Vec3(0, 1e-7, -10), 8.0},
             {Vec3(3, 0, -14), M_PI}, {Vec3(6.000000000000001, 0, -18), 4}, {Vec3(-3, 0, -14), 3}};
  g.edges = {{0, 1}, {1, 2}, {2, 3}, {3, 4}, {2, 5}};
  Centreline c = centreline_from_graph(g);
  c.branches[0].name = "aorta";
  c.branches[1].name = "left iliac";  // a name with a space
  return c;
}

void expect_same(const Centreline& a, const Centreline& b, bool edges = true) {
  ASSERT_EQ(a.nodes.size(), b.nodes.size());
  for (size_t i = 0; i < a.nodes.size(); ++i) {
    EXPECT_EQ(a.nodes[i].position_mm, b.nodes[i].position_mm) << "node " << i;
    EXPECT_EQ(a.nodes[i].radius_mm, b.nodes[i].radius_mm) << "node " << i;
  }
  ASSERT_EQ(a.branches.size(), b.branches.size());
  for (size_t k = 0; k < a.branches.size(); ++k) {
    EXPECT_EQ(a.branches[k].nodes, b.branches[k].nodes) << "branch " << k;
    EXPECT_EQ(a.branches[k].parent, b.branches[k].parent) << "branch " << k;
    EXPECT_EQ(a.branches[k].name, b.branches[k].name) << "branch " << k;
  }
  if (edges) {
    EXPECT_EQ(a.edges, b.edges);
  }
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

void write(const fs::path& p, const std::string& text) {
  std::ofstream out(p);
  out << text;
}


}  // namespace

// ---- formats and dispatch -----------------------------------------------------------------------

TEST(CentrelineIo, FormatNames) {
  EXPECT_EQ(parse_centreline_format("vtp", "--format"), CentrelineFormat::Vtp);
  EXPECT_EQ(parse_centreline_format("json", "--format"), CentrelineFormat::Json);
  EXPECT_EQ(parse_centreline_format("skeleton", "--format"), CentrelineFormat::Skeleton);
  std::string detail;
  EXPECT_EQ(test::input_error_subject([] { parse_centreline_format("stl", "--format"); }, &detail), "--format");
  EXPECT_NE(detail.find("vtp, json, skeleton"), std::string::npos);
  EXPECT_EQ(centreline_format_of("a/b.VTP"), CentrelineFormat::Vtp);
  EXPECT_EQ(centreline_format_of("b.vtk"), CentrelineFormat::Vtp);
  EXPECT_EQ(centreline_format_of("b.json"), CentrelineFormat::Json);
  EXPECT_EQ(centreline_format_of("b.skel"), CentrelineFormat::Skeleton);
  EXPECT_EQ(centreline_format_of("b.skeleton"), CentrelineFormat::Skeleton);
  EXPECT_EQ(centreline_format_of("b.txt"), CentrelineFormat::Skeleton);
  EXPECT_EQ(test::input_error_subject([] { centreline_format_of("b.stl"); }, &detail), "b.stl");
  EXPECT_NE(detail.find(".skeleton"), std::string::npos);
}

// ---- VTP ------------------------------------------------------------------------------------------

TEST(CentrelineIo, VtpRoundTripKeepsParentsNamesAndSharedJunctions) {
  const Centreline c = y_centreline();
  const fs::path dir = test::scratch_dir();
  for (const char* name : {"y.vtp", "y.vtk"}) {
    write_centreline_as(c, dir / name, CentrelineFormat::Vtp);
    const Centreline back = read_centreline_file(dir / name);
    expect_same(c, back);
  }
  // the legacy file (binary, with text headers) names its arrays
  const std::string text = slurp(dir / "y.vtk");
  for (const char* array : {"MaximumInscribedSphereRadius", "BranchId", "ParentBranchId", "Length_mm", "BranchName"})
    EXPECT_NE(text.find(array), std::string::npos) << array;
}

TEST(CentrelineIo, VmtkStyleFileIsWeldedAndParentsRecovered) {
  // three polylines, the junction (0,0,-10) repeated in each (once off by 1e-8 mm), only a Radius
  // array, no branch arrays: as VMTK's branch extractor writes them
  const fs::path p = test::scratch_dir() / "vmtk.vtk";
  write(p,
        "# vtk DataFile Version 3.0\n"
        "vmtk centerlines\n"
        "ASCII\n"
        "DATASET POLYDATA\n"
        "POINTS 7 double\n"
        "0 0 0  0 0 -5  0 0 -10\n"
        "0 0 -10  5 0 -18\n"
        "1e-8 0 -10  -5 0 -18\n"
        "LINES 3 10\n"
        "3 0 1 2\n"
        "2 3 4\n"
        "2 5 6\n"
        "POINT_DATA 7\n"
        "SCALARS Radius double 1\n"
        "LOOKUP_TABLE default\n"
        "10 9 8 8 4 8 3\n");
  const Centreline c = read_centreline_file(p);
  ASSERT_EQ(c.nodes.size(), 5u);
  ASSERT_EQ(c.branches.size(), 3u);
  EXPECT_EQ(c.branches[0].nodes, (Nodes{0, 1, 2}));
  EXPECT_EQ(c.branches[1].nodes, (Nodes{2, 3}));
  EXPECT_EQ(c.branches[2].nodes, (Nodes{2, 4}));
  EXPECT_EQ(c.branches[0].parent, -1);
  EXPECT_EQ(c.branches[1].parent, 0);
  EXPECT_EQ(c.branches[2].parent, 0);
  EXPECT_EQ(c.edges.size(), 4u);
  EXPECT_EQ(node_degrees(graph_of(c))[2], 3);
  EXPECT_DOUBLE_EQ(c.nodes[4].radius_mm, 3.0);
  // RAS and cm: x and y negated, everything times 10
  MeshReadOptions o;
  o.from_ras = true;
  o.scale_to_mm = 10;
  const Centreline r = read_centreline_file(p, o);
  EXPECT_EQ(r.nodes[3].position_mm, Vec3(-50, 0, -180));
  EXPECT_DOUBLE_EQ(r.nodes[3].radius_mm, 40.0);
}

TEST(CentrelineIo, VtpErrors) {
  const fs::path dir = test::scratch_dir();
  std::string detail;
  EXPECT_EQ(test::input_error_subject([&] { read_centreline_file(dir / "none.vtp"); }), (dir / "none.vtp").string());
  const fs::path nr = dir / "noradius.vtk";
  write(nr, "# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 2 double\n0 0 0 1 0 0\nLINES 1 3\n2 0 1\n");
  EXPECT_EQ(test::input_error_subject([&] { read_centreline_file(nr); }, &detail), nr.string());
  EXPECT_NE(detail.find("Radius"), std::string::npos);
  const fs::path nl = dir / "nolines.vtk";
  write(nl,
        "# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 2 double\n0 0 0 1 0 0\n"
        "POINT_DATA 2\nSCALARS Radius double 1\nLOOKUP_TABLE default\n1 1\n");
  EXPECT_EQ(test::input_error_subject([&] { read_centreline_file(nl); }, &detail), nl.string());
  EXPECT_NE(detail.find("polyline"), std::string::npos);
}

TEST(CentrelineIo, WeldPoints) {
  // chains of near points weld to the lowest index; 1e-6 apart welds, 2e-6 does not
  const std::vector<Vec3> p = {Vec3(0, 0, 0), Vec3(5, 0, 0), Vec3(0, 0, 9e-7), Vec3(0, 0, 1.7e-6), Vec3(5, 0, 2.1e-6)};
  EXPECT_EQ(weld_points(p), (std::vector<int32_t>{0, 1, 0, 0, 4}));
  // a long straight line with equal x (no slow sweep) and every point doubled
  std::vector<Vec3> line;
  for (int i = 0; i < 200000; ++i) line.emplace_back(1.0, 2.0, 0.5 * (i / 2));
  const std::vector<int32_t> w = weld_points(line);
  for (int i = 0; i < 200000; ++i) ASSERT_EQ(w[i], i - i % 2) << i;
}

// ---- JSON -----------------------------------------------------------------------------------------

TEST(CentrelineIo, JsonRoundTripIsExact) {
  const Centreline c = y_centreline();
  const std::string text = format_centreline_json(c);
  expect_same(c, parse_centreline_json(text, "c.json"));
  EXPECT_NE(text.find("\"frame\""), std::string::npos);
  EXPECT_NE(text.find("\"length_mm\""), std::string::npos);
  const fs::path p = test::scratch_dir() / "c.json";
  write_centreline_as(c, p, CentrelineFormat::Json);
  expect_same(c, read_centreline_file(p));
}

TEST(CentrelineIo, JsonErrorsNameTheField) {
  std::string d;
  EXPECT_EQ(test::input_error_subject([&] { parse_centreline_json("{", "c.json"); }, &d), "c.json");
  EXPECT_NE(d.find("not valid JSON"), std::string::npos);
  EXPECT_EQ(test::input_error_subject([&] { parse_centreline_json("[]", "c.json"); }), "c.json");
  test::input_error_subject([&] { parse_centreline_json("{\"branches\":[]}", "c.json"); }, &d);
  EXPECT_NE(d.find("'nodes' is missing"), std::string::npos) << d;
  const std::string nodes = "\"nodes\":[{\"id\":0,\"position_mm\":[0,0,0],\"radius_mm\":1},"
                            "{\"id\":1,\"position_mm\":[1,0,0],\"radius_mm\":1}]";
  test::input_error_subject([&] { parse_centreline_json("{" + nodes + "}", "c.json"); }, &d);
  EXPECT_NE(d.find("'branches' is missing"), std::string::npos) << d;
  test::input_error_subject([&] { parse_centreline_json("{" + nodes + ",\"branches\":[{\"nodes\":[0,2]}]}", "c.json"); }, &d);
  EXPECT_NE(d.find("branches[0].nodes[1]"), std::string::npos) << d;
  EXPECT_NE(d.find("0 to 1"), std::string::npos) << d;
  test::input_error_subject([&] { parse_centreline_json("{" + nodes + ",\"branches\":[{\"nodes\":[0]}]}", "c.json"); }, &d);
  EXPECT_NE(d.find("at least 2"), std::string::npos) << d;
  test::input_error_subject([&] { parse_centreline_json("{" + nodes + ",\"branches\":[{\"nodes\":[0,1],\"parent\":3}]}", "c.json"); },
                &d);
  EXPECT_NE(d.find("branches[0].parent"), std::string::npos) << d;
  test::input_error_subject([&] { parse_centreline_json("{\"nodes\":[{\"position_mm\":[0,0],\"radius_mm\":1}],\"branches\":[]}", "c.json"); },
                &d);
  EXPECT_NE(d.find("nodes[0].position_mm"), std::string::npos) << d;
  test::input_error_subject([&] { parse_centreline_json("{\"nodes\":[{\"position_mm\":[0,0,0]}],\"branches\":[]}", "c.json"); }, &d);
  EXPECT_NE(d.find("nodes[0].radius_mm"), std::string::npos) << d;
  test::input_error_subject([&] { parse_centreline_json("{\"units\":\"cm\",\"nodes\":[],\"branches\":[]}", "c.json"); }, &d);
  EXPECT_NE(d.find("'units'"), std::string::npos) << d;
  test::input_error_subject([&] { parse_centreline_json("{" + nodes + ",\"branches\":[],\"edges\":[[0]]}", "c.json"); }, &d);
  EXPECT_NE(d.find("edges[0]"), std::string::npos) << d;
  // edges may be left out: those of the branches
  const Centreline c = parse_centreline_json("{" + nodes + ",\"branches\":[{\"nodes\":[1,0]}]}", "c.json");
  ASSERT_EQ(c.edges.size(), 1u);
  EXPECT_EQ(c.branches[0].name, "branch_0");
}

// ---- SKELETON -------------------------------------------------------------------------------------

TEST(CentrelineIo, SkeletonNumbersFromTheRoot) {
  // the Y rooted at an arm end: node 4 becomes point 0, numbering follows the branches
  CentrelineGraph g = graph_of(y_centreline());
  const Centreline c = centreline_from_graph(g, 4);
  const std::string text = format_skeleton(c);
  EXPECT_EQ(text.substr(0, text.find("POINTS")),
            "SKELETON\nBRANCHES\n3\n3 0 1 2\n3 2 3 4\n2 2 5\n");
  const Centreline back = parse_skeleton(text, "y.skel");
  ASSERT_EQ(back.nodes.size(), 6u);
  EXPECT_EQ(back.nodes[0].position_mm, c.nodes[4].position_mm);
  EXPECT_EQ(back.nodes[0].radius_mm, c.nodes[4].radius_mm);
  EXPECT_EQ(back.nodes[5].position_mm, c.nodes[5].position_mm);
  EXPECT_EQ(back.branches[1].parent, 0);
  EXPECT_EQ(back.branches[2].parent, 0);
  EXPECT_EQ(back.edges.size(), 5u);
  // writing it again gives the same text (numbering is already depth-first)
  EXPECT_EQ(format_skeleton(back), text);
}

TEST(CentrelineIo, SkeletonRoundTripThroughAFile) {
  const Centreline c = y_centreline();
  const fs::path p = test::scratch_dir() / "y.skeleton";
  write_centreline_as(c, p, CentrelineFormat::Skeleton);
  Centreline back = read_centreline_file(p);
  // names are not stored; numbering is already from the root here, so nodes keep their indices
  Centreline named = c;
  for (size_t b = 0; b < named.branches.size(); ++b) named.branches[b].name = "branch_" + std::to_string(b);
  expect_same(named, back);
}

TEST(CentrelineIo, SkeletonLexicalRules) {
  // comments, commas, blank lines, counts on the header line, CRLF endings; a root in the middle
  // of its line as the thesis allows
  const std::string text =
      "# a skeleton\r\n"
      "SKELETON\r\n"
      "\r\n"
      "BRANCHES 2   # two\r\n"
      "3, 1, 0, 2\r\n"
      "2 0 3\r\n"
      "POINTS 4\r\n"
      "0 0 0 2.5\r\n"
      "0,0,-1, 2\r\n"
      "0 0 1 2\r\n"
      "1e1 0 0 1e0\r\n";
  const Centreline c = parse_skeleton(text, "s.txt");
  ASSERT_EQ(c.branches.size(), 2u);
  EXPECT_EQ(c.branches[0].nodes, (Nodes{1, 0, 2}));
  EXPECT_EQ(c.branches[1].nodes, (Nodes{0, 3}));
  EXPECT_EQ(c.branches[1].parent, 0);  // its first point lies on branch 0
  EXPECT_EQ(c.nodes[3].position_mm, Vec3(10, 0, 0));
  EXPECT_EQ(c.nodes[3].radius_mm, 1.0);
  EXPECT_EQ(c.nodes[0].radius_mm, 2.5);
}

TEST(CentrelineIo, SkeletonErrorsGiveTheLine) {
  struct Case {
    std::string text, subject, detail;
  };
  const std::vector<Case> cases = {
      {"", "s:1", "the file is empty"},
      {"# only a comment\n", "s:1", "the file is empty"},
      {"SKELETONS\n", "s:1", "expected the header 'SKELETON'"},
      {"SKELETON 3\n", "s:1", "stands alone"},
      {"SKELETON\n", "s:1", "the file ends early"},
      {"SKELETON\nPOINTS 0\n", "s:2", "expected the header 'BRANCHES'"},
      {"SKELETON\nBRANCHES x\n", "s:2", "'x' is not a whole number"},
      {"SKELETON\nBRANCHES 1 2\n", "s:2", "at most a count"},
      {"SKELETON\nBRANCHES\n\n1 2\n", "s:4", "alone on this line"},
      {"SKELETON\nBRANCHES 1\n1 0\nPOINTS 1\n0 0 0 1\n", "s:3", "'1' is not a whole number >= 2"},
      {"SKELETON\nBRANCHES 1\n3 0 1\nPOINTS 2\n0 0 0 1\n1 0 0 1\n", "s:3", "2 point numbers after the count 3"},
      {"SKELETON\nBRANCHES 1\n2 0 -1\nPOINTS 2\n0 0 0 1\n1 0 0 1\n", "s:3", "'-1' is not a whole number >= 0"},
      {"SKELETON\nBRANCHES 1\n2 0 2\nPOINTS 2\n0 0 0 1\n1 0 0 1\n", "s:3", "point number 2 is out of range"},
      {"SKELETON\nBRANCHES 2\n2 0 1\nPOINTS 2\n0 0 0 1\n1 0 0 1\n", "s:4", "'POINTS' after 1 branch records"},
      {"SKELETON\nBRANCHES 1\n2 0 1\n2 1 0\nPOINTS 2\n0 0 0 1\n1 0 0 1\n", "s:4", "more records than the header's count"},
      {"SKELETON\nBRANCHES 1\n2 0 1\n", "s:3", "the file ends early; expected the header 'POINTS'"},
      {"SKELETON\nBRANCHES 1\n2 0 1\nPOINTS 2\n0 0 0 1\n", "s:5", "the file ends early; expected point record 2 of 2"},
      {"SKELETON\nBRANCHES 1\n2 0 1\nPOINTS 2\n0 0 0 1\n1 0 0\n", "s:6", "3 fields"},
      {"SKELETON\nBRANCHES 1\n2 0 1\nPOINTS 2\n0 0 0 1\n1 nan 0 1\n", "s:6", "'nan' is not a finite number (y, mm)"},
      {"SKELETON\nBRANCHES 1\n2 0 1\nPOINTS 2\n0 0 0 1\n1 0 0 -1\n", "s:6", "radius is -1"},
      {"SKELETON\nBRANCHES 1\n2 0 1\nPOINTS 2\n0 0 0 1\n1 0 0 1\n\n# end\n5 5 5 1\n", "s:9",
       "more records than the header's count of 2 points"},
  };
  for (const auto& k : cases) {
    std::string detail;
    EXPECT_EQ(test::input_error_subject([&] { parse_skeleton(k.text, "s"); }, &detail), k.subject) << k.text;
    EXPECT_NE(detail.find(k.detail), std::string::npos) << k.text << "\n -> " << detail;
  }
  // a missing file names the file
  const fs::path none = test::scratch_dir() / "none.skel";
  EXPECT_EQ(test::input_error_subject([&] { read_centreline_file(none); }), none.string());
}
