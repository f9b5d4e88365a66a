// Targets that leave nothing to move (every chain bone IK-locked, or a head target on a root bone):
// every method returns the start untouched, finite residuals and converged == false, and the linear
// algebra underneath accepts empty systems. Before, Eigen ran on empty matrices and crashed.
#include "rigs.hpp"

using namespace rigs;
using pinvik::JointSettings;
using pinvik::Options;

namespace {

struct Case {
  const char* name;
  Method method;
  double rest_weight;
};

const Case kCases[] = {{"pinv", Method::Pinv, 0.0}, {"dls", Method::Dls, 0.0}, {"lm", Method::Lm, 0.0},
                       {"pinv_rest", Method::Pinv, 0.5}, {"dls_rest", Method::Dls, 0.5},
                       {"lm_rest", Method::Lm, 0.5}};

Options options(const Case& c) {
  Options o;
  o.method = c.method;
  o.rest_weight = c.rest_weight;
  o.restarts = 3;  // nothing to restart either
  return o;
}

Skeleton locked_chain() {
  Skeleton s = straight_chain({1.0, 1.0});
  JointSettings j;
  j.lock = {{true, true, true}};
  s.set_ik(0, j);
  s.set_ik(1, j);
  return s;
}

void expect_untouched(const pinvik::Result& r, const Mat4List& basis) {
  ASSERT_EQ(r.basis.size(), basis.size());
  for (size_t b = 0; b < basis.size(); ++b) EXPECT_EQ(r.basis[b], basis[b]) << "bone " << b;
  ASSERT_EQ(r.residuals.size(), 1u);
  EXPECT_TRUE(std::isfinite(r.residuals[0]));
  EXPECT_GT(r.residuals[0], 0.1);
  EXPECT_FALSE(r.converged);
  EXPECT_EQ(r.iterations, 0);
}

}  // namespace

class NoFreedom : public ::testing::TestWithParam<Case> {};

TEST_P(NoFreedom, HeadTargetOnARootBone) {
  const Skeleton s({-1}, Mat4List{Mat4::Identity()}, {1.0});
  Target t;
  t.bone = 0;
  t.position = Vec3(1, 2, 3);
  t.use_tail = false;  // the head of a root moves only with its (absent) parent
  const Mat4List basis{Mat4::Identity()};
  expect_untouched(pinvik::solve(s, basis, {t}, options(GetParam())), basis);
}

TEST_P(NoFreedom, EveryChainBoneLocked) {
  const Skeleton s = locked_chain();
  Target t;
  t.bone = 1;
  t.position = Vec3(1, 1, 0);
  const Mat4List basis{Mat4::Identity(), Mat4::Identity()};
  expect_untouched(pinvik::solve(s, basis, {t}, options(GetParam())), basis);
}

TEST_P(NoFreedom, SequenceOfLockedFrames) {
  const Skeleton s = locked_chain();
  Target t;
  t.bone = 1;
  const Mat4List basis{Mat4::Identity(), Mat4::Identity()};
  const auto seq = pinvik::solve_sequence(s, basis, {t}, {Vec3(1, 1, 0), Vec3(0, 0, 5)}, {}, options(GetParam()));
  ASSERT_EQ(seq.frames, 2);
  for (size_t i = 0; i < seq.basis.size(); ++i) EXPECT_EQ(seq.basis[i], basis[i % 2]);
  for (double r : seq.residuals) EXPECT_TRUE(std::isfinite(r));
  EXPECT_FALSE(seq.converged[0] || seq.converged[1]);
}

INSTANTIATE_TEST_SUITE_P(Methods, NoFreedom, ::testing::ValuesIn(kCases),
                         [](const auto& info) { return std::string(info.param.name); });

TEST(Linear, EmptySystemsSolveToZero) {
  for (const auto& [rows, cols] : {std::pair{3, 0}, std::pair{0, 4}, std::pair{0, 0}}) {
    const MatX J(rows, cols);
    const VecX e = VecX::Ones(rows);
    VecX x;
    pinvik::pinv_solve(J, e, x);
    EXPECT_EQ(x, VecX::Zero(cols));
    pinvik::dls_solve(J, e, 1e-3, x);
    EXPECT_EQ(x, VecX::Zero(cols));
    EXPECT_EQ(pinvik::pinv_matrix(J), MatX::Zero(cols, rows));
    EXPECT_EQ(pinvik::dls_matrix(J, 1e-3), MatX::Zero(cols, rows));
    EXPECT_EQ(pinvik::null_space_project(J, VecX::Ones(cols)), VecX::Ones(cols));
  }
}
