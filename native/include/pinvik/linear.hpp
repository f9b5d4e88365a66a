// The linear steps of the lecture: pseudo-inverse, damped least squares, null-space projection.
#pragma once
#include <Eigen/Cholesky>

#include "pinvik/types.hpp"

namespace pinvik {

// The minimum-norm least-squares x of J x = e: J^T (J J^T)^-1 e or (J^T J)^-1 J^T e when J has full
// rank, a complete orthogonal decomposition otherwise.
void pinv_solve(const MatX& J, const VecX& e, VecX& x);
// x = J^T (J J^T + lambda2 I)^-1 e, solved in whichever of the two spaces is smaller.
void dls_solve(const MatX& J, const VecX& e, double lambda2, VecX& x);
// dls_solve's factorisation, kept: solve() gives dls_solve's x for any e, bit for bit, at the cost of two
// triangular solves and a product with J, so a step can reuse the Jacobian (and damping) of the step
// before: a chord step. factor() is false when the damped system could not be factored (then call
// dls_solve), solve() when x came out non-finite.
class DampedSystem {
 public:
  bool factor(const MatX& J, double lambda2);
  bool solve(const VecX& e, VecX& x) const;

 private:
  MatX J_;
  Eigen::LLT<MatX> llt_;
  bool wide_ = true, ok_ = false;
};
// The same operators as explicit matrices (n x m), for when they must be composed.
MatX pinv_matrix(const MatX& J);
MatX dls_matrix(const MatX& J, double lambda2);
// (I - J+ J) z: moves nothing the rows of J can see.
VecX null_space_project(const MatX& J, const VecX& z);

}  // namespace pinvik
