#include "pinvik/linear.hpp"

#include <Eigen/Cholesky>
#include <Eigen/QR>

namespace pinvik {

void pinv_solve(const MatX& J, const VecX& e, VecX& x) {
  if (J.rows() <= J.cols()) {
    const MatX JJt = J * J.transpose();
    Eigen::LDLT<MatX> ldlt(JJt);
    const VecX D = ldlt.vectorD().cwiseAbs();
    const double top = D.size() ? D.maxCoeff() : 0.0;
    if (ldlt.info() == Eigen::Success && top > 0 && D.minCoeff() > 1e-12 * top) {
      x.noalias() = J.transpose() * ldlt.solve(e);
      if (x.allFinite()) return;
    }
  }
  Eigen::CompleteOrthogonalDecomposition<MatX> cod(J);
  x = cod.solve(e);
  if (!x.allFinite()) x.setZero(J.cols());
}

void dls_solve(const MatX& J, const VecX& e, double lambda2, VecX& x) {
  if (J.rows() <= J.cols()) {
    MatX A = J * J.transpose();
    A.diagonal().array() += lambda2;
    x.noalias() = J.transpose() * A.llt().solve(e);
  } else {
    MatX A = J.transpose() * J;
    A.diagonal().array() += lambda2;
    x = A.llt().solve(J.transpose() * e);
  }
  if (!x.allFinite()) pinv_solve(J, e, x);
}

VecX null_space_project(const MatX& J, const VecX& z) {
  VecX correction;
  pinv_solve(J, J * z, correction);
  return z - correction;
}

}  // namespace pinvik
