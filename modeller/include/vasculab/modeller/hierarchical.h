#pragma once
// Griffin's hierarchical segmentation as the thesis adapts it (chapter 4): every voxel starts as a
// region and adjacent regions merge locally, in rounds, while the result stays consistent with
// interior/exterior marks; 2-D on one slice, 3-D, and the thesis's 2.5-D extension.
//
// The rule, precisely:
//  - regions are face-connected (4-neighbours in a slice, 6 in 3-D);
//  - region statistics: mean intensity m and mean Laplacian l, the mean over the region's voxels
//    of the discrete Laplacian (second differences divided by spacing^2, in the slice's two axes
//    for 2-D and all three for 3-D, replicated borders), intensity/mm^2;
//  - the strength of the edge between regions a and b is
//        s = dI * atan2(dI, |L|),  dI = |m_a - m_b|,  L = (l_a + l_b) / 2,
//    i.e. dI * atan(dI / |L|) with |L| = 0 giving dI * pi/2 and dI = 0 giving 0;
//  - an edge between a region holding interior marks and one holding exterior marks is never
//    merged (it is left out of every comparison);
//  - each round, every region finds its weakest mergeable edge (equal strengths ordered by the
//    regions' numbers, a fixed deterministic order), and every edge that is the weakest of both
//    its regions merges them (mutual-minimum merging); all of a round's merges are decided on
//    the statistics at its start. Rounds repeat until no mergeable edge is left. Then every
//    region holds only interior or only exterior marks, and the regions with interior marks are
//    the foreground;
//  - atan is evaluated by a polynomial (Abramowitz-Stegun 4.4.49, error < 1e-5 rad).
// Early rounds sweep the whole region graph; once few regions are left, each round revisits only
// the regions next to the previous round's merges (same rule, far fewer visits).
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "vasculab/modeller/image.h"
#include "vasculab/modeller/thesis_formats.h"

namespace vasculab {

class Progress;

/// An interior or exterior mark at an LPS position (mm). `source` names where it came from
/// ("marks.txt:12", "--skeleton s.txt:4") for error messages.
struct Mark {
  Vec3 position_mm;
  bool interior = true;
  std::string source;
};

/// Marks of a seed file (every view) followed by skeletal points as interior marks.
std::vector<Mark> marks_from_seeds(const SeedFile& seeds, const std::string& source);
std::vector<Mark> marks_from_points(const std::vector<Vec3>& points_mm, bool interior, const std::string& source);

/// 2-D segmentation of slice `slice` along index axis `axis` (0 i / sagittal, 1 j / coronal,
/// 2 k / axial) of `image`, using the marks whose nearest voxel lies in that slice (others are
/// ignored). Returns a 0/1 mask on the image's grid, zero outside the slice. Throws InputError
/// ("--axis", "--slice") for a bad slice, (mark source) for a mark outside the image or two
/// conflicting marks on one voxel, and ("--marks") when the slice holds no interior or no exterior
/// mark.
Image<uint8_t> hierarchical_segment_2d(const Image<float>& image, int axis, int64_t slice, const std::vector<Mark>& marks);

/// 3-D segmentation of the whole volume from all `marks`. Memory: about 100 bytes per voxel.
/// Throws as hierarchical_segment_2d does.
Image<uint8_t> hierarchical_segment_3d(const Image<float>& image, const std::vector<Mark>& marks,
                                       Progress* progress = nullptr);

/// The thesis's 2.5-D extension. First every slice view of `seeds` (axis >= 0) is segmented in 2-D
/// from its own marks plus the `extra` marks (3d views, skeletal points) that fall in its slice;
/// the results (interior and exterior) become marks, where two views cross and disagree the voxel
/// is left unmarked. Then every slice along each chosen axis is segmented in 2-D from the marks it
/// crosses (plus `extra` marks in it); a slice whose marks are not of both kinds stays exterior
/// (the thesis fills an interior-only slice wholly, which is never the lumen). The result counts,
/// per voxel, how many chosen axes call it interior (0..3).
/// `axes`: which index axes to extend along; all false picks the default: the axes that no view
/// uses, or all three when the views use every axis. Throws InputError naming the view's line for
/// a view whose marks lie off its slice or are not of both kinds, and ("--marks") when there is no
/// slice view.
Image<uint8_t> hierarchical_segment_25d(const Image<float>& image, const SeedFile& seeds, const std::string& source,
                                        const std::vector<Mark>& extra, std::array<bool, 3> axes,
                                        Progress* progress = nullptr);

/// The axes hierarchical_segment_25d extends along for these views and this `axes` request.
std::array<bool, 3> default_extension_axes(const SeedFile& seeds, std::array<bool, 3> axes);

/// The core: segments an nx*ny*nz box of `values` (x fastest; an axis of size 1, as in a slice,
/// is ignored by the Laplacian and has no neighbours) with `marks` per voxel (0 none, 1 interior, 2
/// exterior). `spacing_mm` scales the Laplacian. Returns 1 for foreground voxels, 0 otherwise.
/// Without marks of both kinds everything merges into one region; the callers above refuse that.
std::vector<uint8_t> hierarchical_merge(const std::array<int64_t, 3>& size, const Vec3& spacing_mm,
                                        const std::vector<float>& values, const std::vector<uint8_t>& marks);

}  // namespace vasculab
