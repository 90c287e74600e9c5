#include "common/slam/nested_dissection.h"

#include <gtest/gtest.h>

#include <set>
#include <vector>

#include <ceres/autodiff_cost_function.h>
#include <ceres/solver.h>

namespace semedge::slam {
namespace {

// r = x_a - x_b - d: the difference of two unknowns.
struct Difference {
  template <typename T>
  bool operator()(const T* a, const T* b, T* residual) const {
    residual[0] = a[0] - b[0] - T(d);
    return true;
  }
  double d;
};

// r = x - t: a prior on one unknown.
struct Prior {
  template <typename T>
  bool operator()(const T* x, T* residual) const {
    residual[0] = x[0] - T(t);
    return true;
  }
  double t;
};

// A grid of unknowns, each tied to its right and lower neighbour, as keyframes of many drives
// are along a road; the exact solution is `truth`.
class GridProblem {
 public:
  GridProblem(int width, int height) : width_(width), height_(height), x_(width * height, 0.0) {
    for (int i = 0; i < width * height; ++i) truth_.push_back(0.1 * i - 0.003 * i * i);
    for (int r = 0; r < height; ++r) {
      for (int c = 0; c < width; ++c) {
        const int i = Index(c, r);
        problem_.AddResidualBlock(new ceres::AutoDiffCostFunction<Prior, 1, 1>(new Prior{truth_[i]}), nullptr, &x_[i]);
        for (const int j : {c + 1 < width ? Index(c + 1, r) : -1, r + 1 < height ? Index(c, r + 1) : -1}) {
          if (j < 0) continue;
          problem_.AddResidualBlock(new ceres::AutoDiffCostFunction<Difference, 1, 1, 1>(
                                        new Difference{truth_[i] - truth_[j]}),
                                    nullptr, &x_[i], &x_[j]);
        }
      }
    }
  }
  int Index(int c, int r) const { return r * width_ + c; }
  // Whether the grid without `removed` falls apart.
  bool Disconnected(const std::set<int>& removed) const {
    std::vector<int> component(width_ * height_, -1);
    int num_components = 0;
    for (int start = 0; start < width_ * height_; ++start) {
      if (removed.count(start) || component[start] >= 0) continue;
      std::vector<int> stack = {start};
      component[start] = num_components;
      while (!stack.empty()) {
        const int i = stack.back();
        stack.pop_back();
        const int c = i % width_, r = i / width_;
        for (const auto& [dc, dr] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
          if (c + dc < 0 || c + dc >= width_ || r + dr < 0 || r + dr >= height_) continue;
          const int j = Index(c + dc, r + dr);
          if (removed.count(j) || component[j] >= 0) continue;
          component[j] = num_components;
          stack.push_back(j);
        }
      }
      ++num_components;
    }
    return num_components > 1;
  }

  ceres::Problem& problem() { return problem_; }
  std::vector<double>& x() { return x_; }
  const std::vector<double>& truth() const { return truth_; }

 private:
  int width_, height_;
  std::vector<double> x_, truth_;
  ceres::Problem problem_;
};

TEST(NestedDissectionOrdering, OrdersEveryBlockOnceEndingWithASmallSeparator) {
  constexpr int kWidth = 60, kHeight = 8;
  GridProblem grid(kWidth, kHeight);
  absl::StatusOr<std::shared_ptr<ceres::ParameterBlockOrdering>> ordering =
      NestedDissectionOrdering(grid.problem());
  ASSERT_TRUE(ordering.ok()) << ordering.status();
  ASSERT_EQ((*ordering)->NumElements(), kWidth * kHeight);
  ASSERT_EQ((*ordering)->NumGroups(), kWidth * kHeight);
  std::vector<int> position_of(kWidth * kHeight, -1);
  for (int i = 0; i < kWidth * kHeight; ++i) {
    const int group = (*ordering)->GroupId(&grid.x()[i]);
    ASSERT_GE(group, 0);
    ASSERT_LT(group, kWidth * kHeight);
    EXPECT_EQ(position_of[group], -1) << "two blocks at position " << group;
    position_of[group] = i;
  }
  // Eliminated last: a separator of the two halves, about a column of the grid (the natural
  // order ends with the last row instead, whose removal splits nothing).
  std::set<int> last;
  int suffix = 0;
  while (suffix < kWidth * kHeight && !grid.Disconnected(last)) {
    last.insert(position_of[kWidth * kHeight - 1 - suffix]);
    ++suffix;
  }
  EXPECT_GE(suffix, kHeight);
  EXPECT_LE(suffix, 2 * kHeight);
}

TEST(NestedDissectionOrdering, SolvesAsTheDefaultOrderingDoes) {
  GridProblem grid(40, 6);
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  options.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  absl::StatusOr<std::shared_ptr<ceres::ParameterBlockOrdering>> ordering =
      NestedDissectionOrdering(grid.problem());
  ASSERT_TRUE(ordering.ok()) << ordering.status();
  options.linear_solver_ordering = *ordering;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &grid.problem(), &summary);
  ASSERT_TRUE(summary.IsSolutionUsable()) << summary.message;
  for (size_t i = 0; i < grid.x().size(); ++i) EXPECT_NEAR(grid.x()[i], grid.truth()[i], 1e-9) << i;
}

TEST(NestedDissectionOrdering, TakesAProblemWithoutResiduals) {
  ceres::Problem problem;
  double x[2] = {1.0, 2.0};
  problem.AddParameterBlock(x, 2);
  absl::StatusOr<std::shared_ptr<ceres::ParameterBlockOrdering>> ordering = NestedDissectionOrdering(problem);
  ASSERT_TRUE(ordering.ok()) << ordering.status();
  EXPECT_EQ((*ordering)->NumElements(), 1);
  ceres::Problem empty;
  ordering = NestedDissectionOrdering(empty);
  ASSERT_TRUE(ordering.ok()) << ordering.status();
  EXPECT_EQ((*ordering)->NumElements(), 0);
}

}  // namespace
}  // namespace semedge::slam
