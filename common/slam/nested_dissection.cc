#include "common/slam/nested_dissection.h"

#include <algorithm>
#include <unordered_map>
#include <vector>

#include <cholmod.h>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace semedge::slam {

absl::StatusOr<std::shared_ptr<ceres::ParameterBlockOrdering>> NestedDissectionOrdering(
    const ceres::Problem& problem) {
  auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
  // The free blocks numbered as the residual blocks (in the order they were added) first use
  // them: Ceres lists parameter blocks by address, which would make the ordering, and with
  // it the last bits of a solution, differ from run to run. Constant blocks are left out of
  // the graph (one shared by many residuals would join everything), as are blocks in no
  // residual; Ceres drops both from the solve.
  std::vector<double*> blocks;
  std::unordered_map<const double*, int> index_of;

  // The pattern of the Jacobian's transpose by blocks: a column per residual block holding
  // its free parameter blocks. CHOLMOD orders the rows of A A', the blocks' adjacency.
  std::vector<ceres::ResidualBlockId> residuals;
  problem.GetResidualBlocks(&residuals);
  std::vector<int> column_start = {0};
  std::vector<int> rows;
  std::vector<double*> parameters;
  for (ceres::ResidualBlockId residual : residuals) {
    problem.GetParameterBlocksForResidualBlock(residual, &parameters);
    const size_t begin = rows.size();
    for (double* block : parameters) {
      if (problem.IsParameterBlockConstant(block)) continue;
      const auto [it, added] = index_of.emplace(block, static_cast<int>(blocks.size()));
      if (added) blocks.push_back(block);
      rows.push_back(it->second);
    }
    std::sort(rows.begin() + static_cast<std::ptrdiff_t>(begin), rows.end());
    rows.erase(std::unique(rows.begin() + static_cast<std::ptrdiff_t>(begin), rows.end()), rows.end());
    column_start.push_back(static_cast<int>(rows.size()));
  }

  std::vector<int> permutation(blocks.size());
  if (!blocks.empty()) {
    cholmod_sparse pattern{};
    pattern.nrow = blocks.size();
    pattern.ncol = residuals.size();
    pattern.nzmax = std::max<size_t>(rows.size(), 1);
    rows.resize(pattern.nzmax);
    pattern.p = column_start.data();
    pattern.i = rows.data();
    pattern.stype = 0;
    pattern.itype = CHOLMOD_INT;
    pattern.xtype = CHOLMOD_PATTERN;
    pattern.dtype = CHOLMOD_DOUBLE;
    pattern.sorted = 1;
    pattern.packed = 1;
    std::vector<int> component_parent(blocks.size());
    std::vector<int> component_of(blocks.size());
    cholmod_common common;
    cholmod_start(&common);
    common.print = 0;  // errors come back as the status below
    const SuiteSparse_long components = cholmod_nested_dissection(
        &pattern, nullptr, 0, permutation.data(), component_parent.data(), component_of.data(), &common);
    const int status = common.status;
    cholmod_finish(&common);
    if (components < 0) {
      return absl::InternalError(absl::StrCat("nested dissection: CHOLMOD failed (status ", status, ")"));
    }
  }
  int group = 0;
  for (int k : permutation) ordering->AddElementToGroup(blocks[k], group++);
  // The rest after them (Ceres wants every block in the ordering).
  std::vector<double*> all_blocks;
  problem.GetParameterBlocks(&all_blocks);
  for (double* block : all_blocks) {
    if (index_of.count(block) == 0) ordering->AddElementToGroup(block, group++);
  }
  return ordering;
}

}  // namespace semedge::slam
