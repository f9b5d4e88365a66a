// The iteration loops behind solve(): each moves theta of one Problem and returns its iteration count.
#pragma once
#include "pinvik/problem.hpp"

namespace pinvik::detail {

// pinv or dls steps with step verification, active-set limits and the null-space objective.
int run_jacobian_steps(Problem& P, VecX& theta, const Options& opt, int max_iterations);
// The `secondary` targets' damped steps in the null space of the others', which are within tolerance at
// theta and stay so (the lecture's null-space objective, with the missed targets' error as H).
int run_null_space_targets(Problem& P, VecX& theta, const Options& opt, const std::vector<int>& secondary,
                           int max_iterations);
// Bound-constrained Levenberg-Marquardt on the same residual.
int run_levenberg_marquardt(Problem& P, VecX& theta, const Options& opt, int max_iterations);
// Closed-form two-bone IK for every target (each must span exactly two moving bones). A straight limb
// bends about the axis it bends about at rest.
void check_two_bone(const Problem& P);
void run_two_bone(Problem& P, VecX& theta);
// Whether pinv and dls start from the closed form: one position target on a free two-bone chain (no
// limit, lock, stiffness, stretch or rest objective), whose exact solutions form the circle the closed
// form picks the nearest point of; the steps then only polish what it leaves (a frame the bones
// cannot reach exactly, an unevenly scaled frame).
bool closed_form_applies(const Problem& P, const Options& opt);

}  // namespace pinvik::detail
