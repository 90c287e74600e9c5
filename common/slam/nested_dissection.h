#pragma once

#include <memory>

#include <ceres/ordered_groups.h>
#include <ceres/problem.h>

#include "absl/status/statusor.h"

namespace semedge::slam {

// A fill-reducing ordering of all the parameter blocks of `problem` by nested dissection
// (CHOLMOD's, on the graph of blocks that share a residual), for sparse Cholesky solves
// (SPARSE_NORMAL_CHOLESKY with SuiteSparse). Each block is a group of its own, so that
// Ceres eliminates them in exactly this order.
//
// Where many drives share a road, the approximate minimum degree ordering that Ceres 2.1 uses
// fills the factor in more: recursive bisection of the road network keeps the separators,
// the keyframes and landmarks at one place, small. (Ceres 2.2 can do this by itself:
// Solver::Options::linear_solver_ordering_type = NESDIS.)
//
//   ceres::Solver::Options options;
//   SEMEDGE_ASSIGN_OR_RETURN(options.linear_solver_ordering, NestedDissectionOrdering(problem));
absl::StatusOr<std::shared_ptr<ceres::ParameterBlockOrdering>> NestedDissectionOrdering(
    const ceres::Problem& problem);

}  // namespace semedge::slam
