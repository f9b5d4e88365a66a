#include "pinvik/linear.hpp"

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <vector>

namespace pinvik {
namespace {

// J J^T is safe to invert: factored, and no pivot below 1e-12 of the largest.
bool well_conditioned(const Eigen::LDLT<MatX, Eigen::Lower>& ldlt) {
  const VecX D = ldlt.vectorD().cwiseAbs();
  const double top = D.size() ? D.maxCoeff() : 0.0;
  return ldlt.info() == Eigen::Success && top > 0 && D.minCoeff() > 1e-12 * top;
}

// J J^T (or J^T J with `transpose`), only its lower triangle filled: what LDLT and LLT read. A small
// product (k <= kSmallGram) adds each column's outer product, one contiguous update of a column of A per
// non-zero entry: a tree's J is mostly zeros (a target's rows see only its own chain's DOFs), and the
// updates vectorise (a 15 x 63 body Jacobian: 0.5 us, against 1.5 us summing products over index lists
// and 44k instructions for a rank update's blocked kernel). A larger one is a dense rank update, or,
// when the non-zeros make it cheaper by a factor of four, products summed column by column over each
// column's non-zero rows. Which way is taken depends only on J's shape and zeros, so the same J always
// gives the same bits.
constexpr Eigen::Index kSmallGram = 48;

MatX gram(const MatX& J, bool transpose = false) {
  const MatX Jt = transpose ? MatX(J.transpose()) : MatX();
  const MatX& M = transpose ? Jt : J;  // the result is M M^T
  const Eigen::Index k = M.rows(), n = M.cols();
  MatX A = MatX::Zero(k, k);
  if (k <= kSmallGram) {
    for (Eigen::Index c = 0; c < n; ++c) {
      const double* v = M.col(c).data();
      // Only up to the column's last non-zero: the products past it are zeros, which would leave
      // every sum as it is (no entry is ever -0), so the bits are those of the full loop.
      Eigen::Index end = k;
      while (end > 0 && v[end - 1] == 0.0) --end;
      for (Eigen::Index b = 0; b < end; ++b) {
        if (v[b] == 0.0) continue;
        const double s = v[b];
        double* a = A.col(b).data();
        for (Eigen::Index r = b; r < end; ++r) a[r] += s * v[r];
      }
    }
    return A;
  }
  double sparse_cost = 0.0;
  for (Eigen::Index c = 0; c < n; ++c) {
    Eigen::Index count = 0;
    for (Eigen::Index r = 0; r < k; ++r) count += M(r, c) != 0.0;
    sparse_cost += 0.5 * static_cast<double>(count) * static_cast<double>(count + 1);
  }
  const double dense_cost = 0.5 * static_cast<double>(k) * static_cast<double>(k + 1) * static_cast<double>(n);
  if (4.0 * sparse_cost > dense_cost) {
    A.selfadjointView<Eigen::Lower>().rankUpdate(M);
    return A;
  }
  std::vector<Eigen::Index> rows(k);
  std::vector<double> values(k);
  for (Eigen::Index c = 0; c < n; ++c) {
    const double* column = M.col(c).data();
    size_t count = 0;
    for (Eigen::Index r = 0; r < k; ++r)
      if (column[r] != 0.0) rows[count] = r, values[count] = column[r], ++count;
    for (size_t a = 0; a < count; ++a) {
      double* out = A.col(0).data() + rows[a];  // row rows[a] of A, stepping by k per column
      for (size_t b = 0; b <= a; ++b) out[rows[b] * k] += values[a] * values[b];
    }
  }
  return A;
}

// A system with no unknowns or no equations: the least-squares solution is zero (Eigen's
// decompositions must not see empty matrices).
bool empty(const MatX& J) { return J.rows() == 0 || J.cols() == 0; }

// The rows of a singular Gram matrix A (full, symmetric) that span it: pivoted Cholesky (LAPACK's
// dpstrf idea), each step taking the largest diagonal entry left in the Schur complement and stopping
// when that falls to 1e-12 of the first pivot, the rounding floor of a product J J^T. Left-looking: a
// step is one matrix-vector product with the columns found so far, and nothing is swapped. Eigen's
// LDLT pivots on A's own diagonal, which does not reveal the rank.
std::vector<int> spanning_set(const MatX& A) {
  const Eigen::Index k = A.rows();
  VecX d = A.diagonal();  // the Schur complement's diagonal
  MatX L = MatX::Zero(k, k);
  std::vector<int> index;
  double first = 0.0;
  for (Eigen::Index r = 0; r < k; ++r) {
    Eigen::Index q;
    const double pivot = d.maxCoeff(&q);
    if (r == 0) first = pivot;
    if (!(pivot > 1e-12 * first)) break;
    VecX column = A.col(q);
    if (r > 0) column.noalias() -= L.leftCols(r) * L.row(q).head(r).transpose();
    column /= std::sqrt(pivot);
    index.push_back(static_cast<int>(q));
    for (int i : index) column[i] = 0.0;  // rows already taken (zero but for rounding)
    L.col(r) = column;
    d -= column.cwiseAbs2();
    for (int i : index) d[i] = -1.0;
  }
  return index;
}

// J+ B for a J whose Gram matrix A (J J^T when `wide`, else J^T J; lower triangle) is singular,
// exactly, from A alone: S, a largest independent set of rows (wide) or columns (tall), spans the
// others, R = M S, and the pseudo-inverse is a least-squares fit over S followed by the minimum-norm
// solution, each an r x r Cholesky system. This costs a few factorisations of A's size; a
// rank-revealing decomposition of J itself cost a 300-bone tree 80% of its solve. Empty when it cannot.
MatX pinv_singular(const MatX& J, bool wide, const MatX& A_lower, const MatX& B) {
  const Eigen::Index k = A_lower.rows();
  const MatX A = A_lower.selfadjointView<Eigen::Lower>();
  std::vector<int> S = spanning_set(A), R;
  if (S.empty()) return MatX::Zero(J.cols(), B.cols());
  const Eigen::Index r = static_cast<Eigen::Index>(S.size());
  std::sort(S.begin(), S.end());
  for (int i = 0, s = 0; i < k; ++i) {
    if (s < r && S[s] == i) ++s;
    else R.push_back(i);
  }
  const Eigen::LLT<MatX> base(A(S, S));
  if (base.info() != Eigen::Success) return MatX();
  if (wide) {  // rows R = M rows S, M = A_RS A_SS^-1
    const MatX Mt = base.solve(A(S, R));
    const MatX Z = (MatX::Identity(r, r) + Mt * Mt.transpose()).llt().solve(B(S, Eigen::all) + Mt * B(R, Eigen::all));
    return J(S, Eigen::all).transpose() * base.solve(Z);
  }
  // Columns R = columns S times N, N = A_SS^-1 A_SR; J x = J_S (x_S + N x_R).
  const MatX N = base.solve(A(S, R));
  const MatX w = base.solve(J(Eigen::all, S).transpose() * B);
  const MatX y = (MatX::Identity(r, r) + N * N.transpose()).llt().solve(w);
  MatX X(J.cols(), B.cols());
  X(S, Eigen::all) = y;
  X(R, Eigen::all) = N.transpose() * y;
  return X;
}

// J+ B when A, J's smaller Gram matrix (lower triangle), is singular: pinv_singular, or a complete
// orthogonal decomposition as the last resort.
MatX pinv_fallback(const MatX& J, bool wide, const MatX& A, const MatX& B) {
  MatX X;
  if (A.allFinite()) {
    X = pinv_singular(J, wide, A, B);
    if (X.size() && X.allFinite()) return X;
  }
  X = Eigen::CompleteOrthogonalDecomposition<MatX>(J).solve(B);
  if (!X.allFinite()) X.setZero(J.cols(), B.cols());
  return X;
}

// J+ B: J^T (J J^T)^-1 B for full row rank, (J^T J)^-1 J^T B for full column rank (A = the smaller
// Gram matrix), pinv_fallback otherwise. B is a vector or a matrix.
template <class Rhs, class Out>
void pinv_apply(const MatX& J, const Rhs& B, Out& X) {
  const bool wide = J.rows() <= J.cols();
  const MatX A = gram(J, !wide);
  const Eigen::LDLT<MatX, Eigen::Lower> ldlt(A);
  if (well_conditioned(ldlt)) {
    if (wide) X.noalias() = J.transpose() * ldlt.solve(B);
    else X = ldlt.solve(J.transpose() * B);
    if (X.allFinite()) return;
  }
  X = pinv_fallback(J, wide, A, B);
}

}  // namespace

void pinv_solve(const MatX& J, const VecX& e, VecX& x) {
  if (empty(J)) {
    x.setZero(J.cols());
    return;
  }
  pinv_apply(J, e, x);
}

namespace {

// (J J^T + lambda2 I) when `wide`, else (J^T J + lambda2 I), factored: what dls_solve and DampedSystem
// both solve with, so the two give the same bits.
bool factor_damped(const MatX& J, double lambda2, bool wide, Eigen::LLT<MatX>& llt) {
  MatX A = gram(J, !wide);
  A.diagonal().array() += lambda2;
  llt.compute(A);
  return llt.info() == Eigen::Success;
}

// y <- (L L^T)^-1 y by forward and back substitution. The systems here are small (3 rows per target):
// plain loops cost a third of the blocked triangular solver's dispatch at 15 x 15.
void substitute(const MatX& L, VecX& y) {
  const int n = static_cast<int>(L.rows());
  // Forward by columns: each y[i] takes the same subtractions in the same order (k ascending) as a
  // row-by-row loop, so the same bits, but down a contiguous column and without one long chain of
  // dependent operations.
  for (int k = 0; k < n; ++k) {
    const double yk = y[k] /= L(k, k);
    const double* column = L.col(k).data();
    for (int i = k + 1; i < n; ++i) y[i] -= column[i] * yk;
  }
  for (int i = n - 1; i >= 0; --i) {
    double s = y[i];
    for (int k = i + 1; k < n; ++k) s -= L(k, i) * y[k];
    y[i] = s / L(i, i);
  }
}

void solve_damped(const MatX& J, bool wide, const Eigen::LLT<MatX>& llt, const VecX& e, VecX& x) {
  if (wide) {
    VecX y = e;
    substitute(llt.matrixLLT(), y);
    x.noalias() = J.transpose() * y;
  } else {
    x.noalias() = J.transpose() * e;
    substitute(llt.matrixLLT(), x);
  }
}

}  // namespace

bool DampedSystem::factor(const MatX& J, double lambda2) {
  ok_ = false;
  if (empty(J)) return false;
  J_ = J;
  wide_ = J.rows() <= J.cols();
  return ok_ = factor_damped(J_, lambda2, wide_, llt_);
}

bool DampedSystem::solve(const VecX& e, VecX& x) const {
  if (!ok_) return false;
  solve_damped(J_, wide_, llt_, e, x);
  return x.allFinite();
}

void dls_solve(const MatX& J, const VecX& e, double lambda2, VecX& x) {
  if (empty(J)) {
    x.setZero(J.cols());
    return;
  }
  const bool wide = J.rows() <= J.cols();
  Eigen::LLT<MatX> llt;
  if (factor_damped(J, lambda2, wide, llt)) solve_damped(J, wide, llt, e, x);
  if (llt.info() != Eigen::Success || !x.allFinite()) pinv_solve(J, e, x);
}

MatX pinv_matrix(const MatX& J) {
  if (empty(J)) return MatX::Zero(J.cols(), J.rows());
  MatX G;
  pinv_apply(J, MatX(MatX::Identity(J.rows(), J.rows())), G);  // one factorisation for every column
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
