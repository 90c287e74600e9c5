// Test helper: a cost functor's residuals and Jacobians against numeric derivatives.
//
//   const std::unique_ptr<ceres::CostFunction> analytic(MyFunctor::Create(...));
//   ceres::NumericDiffCostFunction<MyFunctor, ceres::CENTRAL, ...> numeric(new MyFunctor(...));
//   slam::testing::ExpectSameJacobians(*analytic, numeric, {block0, block1});

#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <ceres/cost_function.h>
#include <gtest/gtest.h>

namespace semedge::slam::testing {

// Evaluates both cost functions at `parameters` and expects equal residuals and Jacobians
// (relative to the Jacobian's scale).
inline void ExpectSameJacobians(const ceres::CostFunction& analytic,
                                const ceres::CostFunction& numeric,
                                const std::vector<double*>& parameters,
                                double tolerance = 1e-6) {
  const int num_residuals = analytic.num_residuals();
  ASSERT_EQ(num_residuals, numeric.num_residuals());
  const std::vector<int32_t>& sizes = analytic.parameter_block_sizes();
  ASSERT_EQ(sizes, numeric.parameter_block_sizes());
  ASSERT_EQ(sizes.size(), parameters.size());
  std::vector<std::vector<double>> analytic_jacobians(sizes.size());
  std::vector<std::vector<double>> numeric_jacobians(sizes.size());
  std::vector<double*> analytic_pointers;
  std::vector<double*> numeric_pointers;
  for (size_t i = 0; i < sizes.size(); ++i) {
    analytic_jacobians[i].resize(num_residuals * sizes[i]);
    numeric_jacobians[i].resize(num_residuals * sizes[i]);
    analytic_pointers.push_back(analytic_jacobians[i].data());
    numeric_pointers.push_back(numeric_jacobians[i].data());
  }
  std::vector<double> analytic_residuals(num_residuals);
  std::vector<double> numeric_residuals(num_residuals);
  ASSERT_TRUE(analytic.Evaluate(parameters.data(), analytic_residuals.data(), analytic_pointers.data()));
  ASSERT_TRUE(numeric.Evaluate(parameters.data(), numeric_residuals.data(), numeric_pointers.data()));
  for (int r = 0; r < num_residuals; ++r) {
    // The same expression in doubles and in Jets rounds alike but for the last bits.
    EXPECT_NEAR(analytic_residuals[r], numeric_residuals[r],
                1e-12 * std::max(1.0, std::abs(numeric_residuals[r])));
  }
  for (size_t i = 0; i < sizes.size(); ++i) {
    const Eigen::Map<const Eigen::MatrixXd> a(analytic_jacobians[i].data(), num_residuals, sizes[i]);
    const Eigen::Map<const Eigen::MatrixXd> n(numeric_jacobians[i].data(), num_residuals, sizes[i]);
    EXPECT_LE((a - n).norm(), tolerance * std::max(1.0, a.norm()))
        << "block " << i << "\nautodiff:\n" << a << "\nnumeric:\n" << n;
  }
}

}  // namespace semedge::slam::testing
