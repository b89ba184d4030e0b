#include "vasculab/modeller/mesh.h"

#include "vasculab/common/error.h"

namespace vasculab {

double Polyline::length_mm() const {
  double sum = 0.0;
  for (size_t i = 1; i < points_mm.size(); ++i) sum += (points_mm[i] - points_mm[i - 1]).norm();
  return sum;
}

int32_t Centreline::add_node(const Vec3& position_mm, double radius_mm) {
  nodes.push_back({position_mm, radius_mm});
  return static_cast<int32_t>(nodes.size() - 1);
}

void Centreline::add_branch(std::string name, std::vector<int32_t> branch_nodes, int32_t parent) {
  VASCULAB_DEMAND(branch_nodes.size() >= 2, "a branch needs at least two nodes");
  for (int32_t n : branch_nodes)
    VASCULAB_DEMAND(n >= 0 && static_cast<size_t>(n) < nodes.size(), "branch node index out of range");
  for (size_t i = 1; i < branch_nodes.size(); ++i) edges.push_back({branch_nodes[i - 1], branch_nodes[i]});
  VASCULAB_DEMAND(parent >= -1 && parent < static_cast<int32_t>(branches.size()), "parent branch index out of range");
  branches.push_back({std::move(name), std::move(branch_nodes), parent});
}

double Centreline::branch_length_mm(size_t b) const {
  VASCULAB_DEMAND(b < branches.size(), "branch index out of range");
  const auto& ids = branches[b].nodes;
  double sum = 0.0;
  for (size_t i = 1; i < ids.size(); ++i) sum += (nodes[ids[i]].position_mm - nodes[ids[i - 1]].position_mm).norm();
  return sum;
}

}  // namespace vasculab
