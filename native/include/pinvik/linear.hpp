// The linear steps of the lecture: pseudo-inverse, damped least squares, null-space projection.
#pragma once
#include "pinvik/types.hpp"

namespace pinvik {

// The minimum-norm least-squares x of J x = e: J^T (J J^T)^-1 e or (J^T J)^-1 J^T e when J has full
// rank, a complete orthogonal decomposition otherwise.
void pinv_solve(const MatX& J, const VecX& e, VecX& x);
// x = J^T (J J^T + lambda2 I)^-1 e, solved in whichever of the two spaces is smaller.
void dls_solve(const MatX& J, const VecX& e, double lambda2, VecX& x);
// The same operators as explicit matrices (n x m), for when they must be composed.
MatX pinv_matrix(const MatX& J);
MatX dls_matrix(const MatX& J, double lambda2);
// (I - J+ J) z: moves nothing the rows of J can see.
VecX null_space_project(const MatX& J, const VecX& z);

}  // namespace pinvik
