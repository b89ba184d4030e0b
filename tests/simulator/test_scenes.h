#pragma once
// Analytic wall scenes shared by the simulator tests.
#include <Eigen/Dense>

#include "vasculab/modeller/bundle.h"

namespace vasculab::test {

/// A half space: lumen where z > -1 (mm), on a 0.25 mm grid of 200 x 40 x 40 voxels from
/// (-10, -5, -5): a flat floor for contact and friction tests.
inline VesselModel floor_at_minus_one() {
  ImageGeometry g;
  g.size = {200, 40, 40};
  g.spacing_mm = Eigen::Vector3d::Constant(0.25);
  g.origin_mm = Eigen::Vector3d(-10, -5, -5);
  Image<float> sdf(g, 0.f);
  for (int64_t k = 0; k < g.size[2]; ++k)
    for (int64_t j = 0; j < g.size[1]; ++j)
      for (int64_t i = 0; i < g.size[0]; ++i) sdf.at(i, j, k) = float(-((g.origin_mm.z() + 0.25 * double(k)) + 1.0));
  return vessel_model_from_sdf(sdf);
}

}  // namespace vasculab::test
