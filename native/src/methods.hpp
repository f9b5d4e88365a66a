// The iteration loops behind solve(): each moves theta of one Problem and returns its iteration count.
#pragma once
#include "pinvik/problem.hpp"

namespace pinvik::detail {

// pinv or dls steps with step verification, active-set limits and the null-space objective.
int run_jacobian_steps(Problem& P, VecX& theta, const Options& opt, int max_iterations);
// Bound-constrained Levenberg-Marquardt on the same residual.
int run_levenberg_marquardt(Problem& P, VecX& theta, const Options& opt, int max_iterations);
// Closed-form two-bone IK for every target (each must span exactly two moving bones).
void check_two_bone(const Problem& P);
void run_two_bone(Problem& P, VecX& theta);

}  // namespace pinvik::detail
