#pragma once

#include <ceres/problem.h>
#include <ceres/solver.h>

namespace semedge::slam {

// ceres::Solve, with every OpenMP parallel region inside it run by the calling thread alone.
//
// The sparse Cholesky solves factor with SuiteSparse's CHOLMOD, whose supernodal
// factorization runs its loops on OpenMP teams of a size it names itself: OMP_NUM_THREADS
// does not reach them. The workers solve on one thread (Solver::Options::num_threads = 1,
// for reproducible results), so those threads only took cores from it and spun waiting for
// each other: on the 44-session tile of scripts/bench.sh merge, on 2 cores, the merge took
// 46.1 s with them and 20.0 s without (same solution). The calling thread's limit on active
// parallel regions is 0 for the solve and restored after it.
//
//   ceres::Solver::Summary summary;
//   slam::SolveOnCallingThread(options, &problem, &summary);
void SolveOnCallingThread(const ceres::Solver::Options& options,
                          ceres::Problem* problem,
                          ceres::Solver::Summary* summary);

}  // namespace semedge::slam
