#include "common/slam/solve.h"

#include <gtest/gtest.h>

#include <omp.h>

#include <ceres/sized_cost_function.h>

namespace semedge::slam {
namespace {

// The size of an OpenMP team that asks for four threads, as CHOLMOD's loops do.
int TeamOfFour() {
  int size = 0;
#pragma omp parallel num_threads(4)
  {
#pragma omp single
    size = omp_get_num_threads();
  }
  return size;
}

// r = x - 1, noting the team TeamOfFour gets while the solver evaluates it.
class Probe : public ceres::SizedCostFunction<1, 1> {
 public:
  explicit Probe(int* team_size) : team_size_(team_size) {}
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    *team_size_ = TeamOfFour();
    residuals[0] = parameters[0][0] - 1.0;
    if (jacobians != nullptr && jacobians[0] != nullptr) jacobians[0][0] = 1.0;
    return true;
  }

 private:
  int* team_size_;
};

TEST(SolveOnCallingThread, RunsParallelRegionsOnOneThreadAndRestoresTheLimit) {
  ASSERT_EQ(TeamOfFour(), 4) << "this process already holds OpenMP to one thread";
  const int max_active_levels = omp_get_max_active_levels();

  double x = 5.0;
  int team_size = 0;
  ceres::Problem problem;
  problem.AddResidualBlock(new Probe(&team_size), nullptr, &x);
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  SolveOnCallingThread(options, &problem, &summary);

  ASSERT_TRUE(summary.IsSolutionUsable()) << summary.message;
  EXPECT_NEAR(x, 1.0, 1e-9);
  EXPECT_EQ(team_size, 1);
  EXPECT_EQ(omp_get_max_active_levels(), max_active_levels);
  EXPECT_EQ(TeamOfFour(), 4);
}

}  // namespace
}  // namespace semedge::slam
