#include "common/slam/solve.h"

#ifdef _OPENMP
#include <omp.h>
#endif

namespace semedge::slam {

void SolveOnCallingThread(const ceres::Solver::Options& options,
                          ceres::Problem* problem,
                          ceres::Solver::Summary* summary) {
#ifdef _OPENMP
  const int max_active_levels = omp_get_max_active_levels();
  omp_set_max_active_levels(0);
  ceres::Solve(options, problem, summary);
  omp_set_max_active_levels(max_active_levels);
#else
  ceres::Solve(options, problem, summary);
#endif
}

}  // namespace semedge::slam
