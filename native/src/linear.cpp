#include "pinvik/linear.hpp"

#include <Eigen/Cholesky>
#include <Eigen/QR>

namespace pinvik {
namespace {

// J J^T is safe to invert: factored, and no pivot below 1e-12 of the largest.
bool well_conditioned(const Eigen::LDLT<MatX, Eigen::Lower>& ldlt) {
  const VecX D = ldlt.vectorD().cwiseAbs();
  const double top = D.size() ? D.maxCoeff() : 0.0;
  return ldlt.info() == Eigen::Success && top > 0 && D.minCoeff() > 1e-12 * top;
}

// J J^T (or J^T J with `transpose`), only its lower triangle filled: what LDLT and LLT read, for half
// the products of a full J * J^T (the bulk of a step on a large tree).
MatX gram(const MatX& J, bool transpose = false) {
  const Eigen::Index k = transpose ? J.cols() : J.rows();
  MatX A = MatX::Zero(k, k);
  if (transpose) A.selfadjointView<Eigen::Lower>().rankUpdate(J.transpose());
  else A.selfadjointView<Eigen::Lower>().rankUpdate(J);
  return A;
}

// A system with no unknowns or no equations: the least-squares solution is zero (Eigen's
// decompositions must not see empty matrices).
bool empty(const MatX& J) { return J.rows() == 0 || J.cols() == 0; }

}  // namespace

void pinv_solve(const MatX& J, const VecX& e, VecX& x) {
  if (empty(J)) {
    x.setZero(J.cols());
    return;
  }
  if (J.rows() <= J.cols()) {
    const Eigen::LDLT<MatX, Eigen::Lower> ldlt(gram(J));
    if (well_conditioned(ldlt)) {
      x.noalias() = J.transpose() * ldlt.solve(e);
      if (x.allFinite()) return;
    }
  }
  x = Eigen::CompleteOrthogonalDecomposition<MatX>(J).solve(e);
  if (!x.allFinite()) x.setZero(J.cols());
}

void dls_solve(const MatX& J, const VecX& e, double lambda2, VecX& x) {
  if (empty(J)) {
    x.setZero(J.cols());
    return;
  }
  if (J.rows() <= J.cols()) {
    MatX A = gram(J);
    A.diagonal().array() += lambda2;
    x.noalias() = J.transpose() * A.llt().solve(e);
  } else {
    MatX A = gram(J, true);
    A.diagonal().array() += lambda2;
    x = A.llt().solve(J.transpose() * e);
  }
  if (!x.allFinite()) pinv_solve(J, e, x);
}

MatX pinv_matrix(const MatX& J) {
  if (empty(J)) return MatX::Zero(J.cols(), J.rows());
  if (J.rows() <= J.cols()) {  // one factorisation for every column, as pinv_solve does for one
    const Eigen::LDLT<MatX, Eigen::Lower> ldlt(gram(J));
    if (well_conditioned(ldlt)) {
      MatX G = J.transpose() * ldlt.solve(MatX::Identity(J.rows(), J.rows()));
      if (G.allFinite()) return G;
    }
  }
  MatX G = Eigen::CompleteOrthogonalDecomposition<MatX>(J).pseudoInverse();
  if (!G.allFinite()) G.setZero(J.cols(), J.rows());
  return G;
}

MatX dls_matrix(const MatX& J, double lambda2) {
  if (empty(J)) return MatX::Zero(J.cols(), J.rows());
  MatX G;
  if (J.rows() <= J.cols()) {
    MatX A = gram(J);
    A.diagonal().array() += lambda2;
    G = J.transpose() * A.llt().solve(MatX::Identity(J.rows(), J.rows()));
  } else {
    MatX A = gram(J, true);
    A.diagonal().array() += lambda2;
    G = A.llt().solve(J.transpose());
  }
  if (!G.allFinite()) G = pinv_matrix(J);
  return G;
}

VecX null_space_project(const MatX& J, const VecX& z) {
  VecX correction;
  pinv_solve(J, J * z, correction);
  return z - correction;
}

}  // namespace pinvik
