// Linear steps: null-space projection, pseudo-inverse solve, damped least squares, checked against
// JacobiSVD and the explicit formulas.
#include <Eigen/LU>

#include "rigs.hpp"

using namespace rigs;
using pinvik::dls_solve;
using pinvik::null_space_project;
using pinvik::pinv_matrix;
using pinvik::pinv_solve;

namespace {

VecX svd_min_norm(const MatX& J, const VecX& e) {
  Eigen::JacobiSVD<MatX> svd(J, Eigen::ComputeThinU | Eigen::ComputeThinV);
  svd.setThreshold(1e-10);
  return svd.solve(e);
}

// (I - J+ J) z from the SVD: z minus its component in the row space of J.
VecX svd_null_project(const MatX& J, const VecX& z) {
  Eigen::JacobiSVD<MatX> svd(J, Eigen::ComputeFullV);
  svd.setThreshold(1e-10);
  const int r = static_cast<int>(svd.rank());
  const MatX V = svd.matrixV().leftCols(r);
  return z - V * (V.transpose() * z);
}

// A rows x cols matrix with the given singular values (rank = number of nonzero ones).
MatX with_singular_values(Rng& g, int rows, int cols, const std::vector<double>& sv) {
  Eigen::HouseholderQR<MatX> qu(random_matx(g, rows, rows)), qv(random_matx(g, cols, cols));
  const MatX U = qu.householderQ(), V = qv.householderQ();
  MatX S = MatX::Zero(rows, cols);
  for (size_t i = 0; i < sv.size(); ++i) S(i, i) = sv[i];
  return U * S * V.transpose();
}

MatX chain_jacobian(const Skeleton& s, const Mat4List& basis, const std::vector<Target>& targets) {
  pinvik::Problem P(s, basis, targets, pinvik::Options{});
  P.evaluate(P.initial_theta());
  MatX J;
  P.jacobian(J);
  return J;
}

}  // namespace

TEST(Linear, NullSpaceProjectionOfRandomWideMatrices) {
  Rng g(401);
  for (int trial = 0; trial < 100; ++trial) {
    const int m = uniform_int(g, 1, 8), n = m + uniform_int(g, 1, 10);
    const MatX J = random_matx(g, m, n);
    const VecX z = random_vecx(g, n);
    const VecX p = null_space_project(J, z);
    EXPECT_LE((J * p).norm(), 1e-10 * (1 + z.norm())) << m << "x" << n;
    EXPECT_LE((p - svd_null_project(J, z)).norm(), 1e-9 * (1 + z.norm()));
    // A projection: applying it twice changes nothing; a null-space vector stays.
    EXPECT_LE((null_space_project(J, p) - p).norm(), 1e-9 * (1 + z.norm()));
  }
}

TEST(Linear, NullSpaceProjectionOfRankDeficientMatrices) {
  Rng g(402);
  for (int trial = 0; trial < 30; ++trial) {
    const MatX J = with_singular_values(g, 4, 7, {3.0, 1.0, 0.2, 0.0});
    const VecX z = random_vecx(g, 7);
    const VecX p = null_space_project(J, z);
    EXPECT_LE((J * p).norm(), 1e-10);
    EXPECT_LE((p - svd_null_project(J, z)).norm(), 1e-9);
  }
  // J = 0: everything is in the null space.
  const VecX z = random_vecx(g, 5);
  EXPECT_LE((null_space_project(MatX::Zero(3, 5), z) - z).norm(), 1e-15);
}

TEST(Linear, NullSpaceProjectionOfChainJacobians) {
  Rng g(403);
  for (int trial = 0; trial < 10; ++trial) {
    const Skeleton s = random_chain(g, 6);
    Target t;
    t.bone = 5;
    t.position = random_vec(g, 1);
    t.use_rotation = trial % 2 == 1;
    const MatX J = chain_jacobian(s, random_pose(g, s, 1.0, 1.0), {t});
    const VecX z = random_vecx(g, static_cast<int>(J.cols()));
    EXPECT_LE((J * null_space_project(J, z)).norm(), 1e-10);
  }
  // A straight chain at rest is singular: every rotation moves the tip off the chain's axis only.
  const Skeleton straight = straight_chain({1.0, 1.0, 1.0, 1.0, 1.0, 1.0});
  Target t;
  t.bone = 5;
  const MatX J = chain_jacobian(straight, identity_basis(6), {t});
  EXPECT_LE(J.row(1).norm(), 1e-12);  // no column moves the tip along Y
  const VecX z = random_vecx(g, static_cast<int>(J.cols()));
  EXPECT_LE((J * null_space_project(J, z)).norm(), 1e-10);
}

TEST(Linear, PinvSolveFullRowRank) {
  Rng g(404);
  for (int trial = 0; trial < 100; ++trial) {
    const int m = uniform_int(g, 1, 8), n = m + uniform_int(g, 0, 8);
    const MatX J = random_matx(g, m, n);
    const VecX e = random_vecx(g, m);
    VecX x;
    pinv_solve(J, e, x);
    ASSERT_EQ(x.size(), n);
    const double cond = Eigen::JacobiSVD<MatX>(J).singularValues()(0) / Eigen::JacobiSVD<MatX>(J).singularValues()(m - 1);
    EXPECT_LE((J * x - e).norm(), 1e-12 * cond * cond * (1 + e.norm())) << m << "x" << n;
    // The minimum-norm solution J^T (J J^T)^-1 e.
    const VecX want = J.transpose() * (J * J.transpose()).fullPivLu().solve(e);
    EXPECT_LE((x - want).norm(), 1e-12 * cond * cond * (1 + want.norm()));
    EXPECT_LE((x - svd_min_norm(J, e)).norm(), 1e-12 * cond * cond * (1 + want.norm()));
  }
}

TEST(Linear, PinvSolveSingularIsMinNormLeastSquares) {
  Rng g(405);
  for (int trial = 0; trial < 50; ++trial) {
    // Wide rank-deficient, tall full-column-rank and tall rank-deficient matrices.
    const int kind = trial % 3;
    const MatX J = kind == 0   ? with_singular_values(g, 4, 6, {2.0, 1.0, 0.5, 0.0})
                   : kind == 1 ? with_singular_values(g, 7, 4, {2.0, 1.0, 0.5, 0.3})
                               : with_singular_values(g, 6, 5, {2.0, 0.7, 0.0, 0.0, 0.0});
    const VecX e = random_vecx(g, static_cast<int>(J.rows()));  // generally not in the range of J
    VecX x;
    pinv_solve(J, e, x);
    EXPECT_LE((x - svd_min_norm(J, e)).norm(), 1e-9) << "kind " << kind;
    // Least squares: the residual is orthogonal to the range of J.
    EXPECT_LE((J.transpose() * (J * x - e)).norm(), 1e-9);
  }
  VecX x;
  pinv_solve(MatX::Zero(3, 4), VecX::Ones(3), x);
  EXPECT_TRUE(x.isZero(0.0));
  ASSERT_EQ(x.size(), 4);
}

// pinv_matrix is pinv_solve for every column at once: full row rank, rank deficient, tall, all zero.
TEST(Linear, PinvMatrixEqualsPinvSolvePerColumn) {
  Rng g(406);
  for (int trial = 0; trial < 40; ++trial) {
    const int kind = trial % 4;
    const MatX J = kind == 0   ? random_matx(g, 3, 7)
                   : kind == 1 ? with_singular_values(g, 4, 6, {2.0, 1.0, 0.5, 0.0})
                   : kind == 2 ? with_singular_values(g, 7, 4, {2.0, 1.0, 0.5, 0.3})
                               : MatX::Zero(3, 5);
    const MatX G = pinv_matrix(J);
    ASSERT_EQ(G.rows(), J.cols());
    ASSERT_EQ(G.cols(), J.rows());
    for (Eigen::Index c = 0; c < J.rows(); ++c) {
      VecX x;
      pinv_solve(J, MatX::Identity(J.rows(), J.rows()).col(c), x);
      EXPECT_LE((G.col(c) - x).norm(), 1e-9 * (1 + x.norm())) << "kind " << kind << " column " << c;
    }
    if (kind == 0) {
      EXPECT_LE((J * G - MatX::Identity(3, 3)).norm(), 1e-9);
    }
  }
}

TEST(Linear, DampedSystemSolvesEveryRightHandSideWithOneFactorisation) {
  Rng g(407);
  for (int trial = 0; trial < 40; ++trial) {  // wide and tall systems, sparse ones too
    const int m = uniform_int(g, 1, 9), n = uniform_int(g, 1, 9);
    MatX J = random_matx(g, m, n);
    for (int i = 0; i < m && trial % 3 == 0; ++i)  // a third of the systems with a third of J zero
      for (int j = 0; j < n; ++j)
        if ((i + j) % 3 == 1) J(i, j) = 0.0;
    const double lambda2 = std::pow(10.0, uniform(g, -6, 0));
    pinvik::DampedSystem system;
    ASSERT_TRUE(system.factor(J, lambda2)) << m << "x" << n;
    const MatX A = J * J.transpose() + lambda2 * MatX::Identity(m, m);
    for (int r = 0; r < 3; ++r) {  // one factorisation, several residuals: what a chord step reuses
      const VecX e = random_vecx(g, m);
      VecX x, same;
      ASSERT_TRUE(system.solve(e, x));
      const VecX want = J.transpose() * A.fullPivLu().solve(e);
      EXPECT_LE((x - want).norm(), 1e-9 * (1 + want.norm()) / std::min(1.0, lambda2 * 1e3)) << m << "x" << n;
      dls_solve(J, e, lambda2, same);
      EXPECT_EQ(x, same) << m << "x" << n;  // the step a fresh solve takes, bit for bit
    }
  }
  pinvik::DampedSystem none;
  VecX x;
  EXPECT_FALSE(none.factor(MatX(0, 3), 1e-3));
  EXPECT_FALSE(none.solve(VecX(0), x));
}

TEST(Linear, DlsSolveWithoutDampingOfARankDeficientJIsTheMinimumNormStep) {
  Rng g(408);
  const MatX J = with_singular_values(g, 4, 6, {2.0, 1.0});  // rank 2: J J^T is singular, its LLT fails
  const VecX e = J * random_vecx(g, 6);                       // consistent
  VecX x;
  dls_solve(J, e, 0.0, x);
  ASSERT_TRUE(x.allFinite());
  EXPECT_LE((x - svd_min_norm(J, e)).norm(), 1e-8 * (1 + x.norm()));
}

TEST(Linear, DlsSolveMatchesExplicitFormula) {
  Rng g(406);
  for (int trial = 0; trial < 100; ++trial) {
    const int m = uniform_int(g, 1, 9), n = uniform_int(g, 1, 9);
    const MatX J = trial % 4 == 0 ? with_singular_values(g, m, n, {1.0}) : random_matx(g, m, n);
    const VecX e = random_vecx(g, m);
    const double lambda2 = std::pow(10.0, uniform(g, -6, 0));
    VecX x;
    dls_solve(J, e, lambda2, x);
    const MatX A = J * J.transpose() + lambda2 * MatX::Identity(m, m);
    const VecX want = J.transpose() * A.fullPivLu().solve(e);
    EXPECT_LE((x - want).norm(), 1e-9 * (1 + want.norm()) / std::min(1.0, lambda2 * 1e3)) << m << "x" << n;
    // The same point is the minimiser of |J x - e|^2 + lambda2 |x|^2.
    const VecX grad = J.transpose() * (J * x - e) + lambda2 * x;
    EXPECT_LE(grad.norm(), 1e-9);
  }
  // lambda2 = 0 with full row rank is the pseudo-inverse step.
  const MatX J = random_matx(g, 3, 6);
  const VecX e = random_vecx(g, 3);
  VecX x, y;
  dls_solve(J, e, 0.0, x);
  pinv_solve(J, e, y);
  EXPECT_LE((x - y).norm(), 1e-10);
}

// A large tree's Jacobian: mostly zeros, rank below both sizes (rows that repeat others' combinations,
// DOFs held on bounds). Gram products summed over the non-zeros and the pivoted-Cholesky pseudo-inverse
// must give what the dense formulas and the SVD give.
MatX sparse_rank_deficient(Rng& g, int rows, int cols, int rank) {
  MatX basis = MatX::Zero(rank, cols);
  for (int i = 0; i < rank; ++i)
    for (int c = 0; c < cols; ++c)
      if (uniform(g, 0, 1) < 0.15) basis(i, c) = uniform(g, -1, 1);
  MatX J(rows, cols);
  for (int r = 0; r < rows; ++r) {
    J.row(r) = r < rank ? MatX(basis.row(r)) : MatX(basis.row(uniform_int(g, 0, rank - 1)) * uniform(g, -2, 2) +
                                                      basis.row(uniform_int(g, 0, rank - 1)));
  }
  return J;
}

TEST(Linear, LargeSparseRankDeficientSystems) {
  Rng g(407);
  for (int trial = 0; trial < 6; ++trial) {
    const bool wide = trial % 2 == 0;
    const MatX J0 = sparse_rank_deficient(g, 120, 160, 70);
    const MatX J = wide ? J0 : MatX(J0.transpose());
    const VecX e = random_vecx(g, static_cast<int>(J.rows()));
    VecX x;
    pinv_solve(J, e, x);
    const VecX want = svd_min_norm(J, e);
    EXPECT_LE((x - want).norm(), 1e-8 * (1 + want.norm())) << (wide ? "wide" : "tall");
    EXPECT_LE((J.transpose() * (J * x - e)).norm(), 1e-8 * (1 + e.norm()));
    const MatX G = pinv_matrix(J);
    EXPECT_LE((G * e - x).norm(), 1e-8 * (1 + x.norm()));
    // Damped least squares on the same J: the closed form, however the Gram matrix is summed.
    const double lambda2 = 1e-3;
    dls_solve(J, e, lambda2, x);
    const MatX A = J * J.transpose() + lambda2 * MatX::Identity(J.rows(), J.rows());
    const VecX dls_want = J.transpose() * A.ldlt().solve(e);
    EXPECT_LE((x - dls_want).norm(), 1e-9 * (1 + dls_want.norm()));
  }
}
