// The linear steps of the lecture: pseudo-inverse, damped least squares, null-space projection.
#pragma once
#include "pinvik/types.hpp"

namespace pinvik {

// x = J^T (J J^T)^-1 e; when J J^T is singular, the minimum-norm least-squares solution instead.
void pinv_solve(const MatX& J, const VecX& e, VecX& x);
// x = J^T (J J^T + lambda2 I)^-1 e, solved in whichever of the two spaces is smaller.
void dls_solve(const MatX& J, const VecX& e, double lambda2, VecX& x);
// The same operators as explicit matrices (n x m), for when they must be composed.
MatX pinv_matrix(const MatX& J);
MatX dls_matrix(const MatX& J, double lambda2);
// (I - J+ J) z: moves nothing the rows of J can see.
VecX null_space_project(const MatX& J, const VecX& z);

}  // namespace pinvik
