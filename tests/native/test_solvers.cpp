// Convergence of pinv, dls and lm on random reachable goals, and the null-space rest objective on
// redundant chains. Goals are FK of random poses; every success is re-checked with independent FK.
#include <functional>

#include "rigs.hpp"

using namespace rigs;
using pinvik::Options;
using pinvik::Result;

namespace {

struct Case {
  Skeleton skel;
  std::vector<Target> targets;
};

// Solves N cases from rest; checks the reported residuals against reference FK on every case and
// counts the successes (converged, within tolerance by reference FK).
int successes(Method m, const std::function<Case(Rng&)>& make, int N, unsigned seed, const char* label,
              int restarts = 0) {
  Rng g(seed);
  int ok = 0;
  long iterations = 0;
  for (int i = 0; i < N; ++i) {
    const Case c = make(g);
    Options opt = options_for(m);
    if (restarts >= 0) opt.restarts = restarts, opt.seed = 7;  // < 0: the defaults
    const Result r = pinvik::solve(c.skel, identity_basis(c.skel.bone_count()), c.targets, opt);
    EXPECT_TRUE(all_finite(r));
    const Mat4List pose = reference_fk(c.skel, r.basis);
    double worst = 0, worst_rot = 0;
    for (size_t t = 0; t < c.targets.size(); ++t) {
      const double d = (effector_point(c.skel, pose, c.targets[t]) - c.targets[t].position).norm();
      EXPECT_NEAR(r.residuals[t], d, 1e-9) << label << " case " << i << " target " << t;
      worst = std::max(worst, d);
      if (c.targets[t].use_rotation) {
        const double a = angle_between(polar_rotation(pose[c.targets[t].bone].topLeftCorner<3, 3>()), c.targets[t].rotation);
        EXPECT_NEAR(r.rotation_residuals[t], a, 1e-7);
        worst_rot = std::max(worst_rot, a);
      }
    }
    // converged means within tolerance; never the other way round.
    if (r.converged) {
      EXPECT_LE(worst, opt.tolerance * (1 + 1e-9)) << label << " case " << i;
      EXPECT_LE(worst_rot, opt.rotation_tolerance * (1 + 1e-6)) << label << " case " << i;
    }
    ok += r.converged && worst <= 1e-5 && worst_rot <= 1e-5;
    iterations += r.iterations;
  }
  std::printf("[   RATE   ] %-4s %-28s %2d/%d converged, mean %.1f iterations\n", pinvik::method_name(m), label, ok,
              N, static_cast<double>(iterations) / N);
  return ok;
}

Case chain_case(Rng& g) {
  Case c{random_chain(g, uniform_int(g, 5, 8)), {}};
  const int n = c.skel.bone_count();
  const Mat4List pose = reference_fk(c.skel, random_pose(g, c.skel, 1.0, 1.0));
  Target t;
  t.bone = n - 1;
  t.position = tail_of(pose[n - 1], c.skel.length(n - 1));
  c.targets.push_back(t);
  return c;
}

Case tree_case(Rng& g) {
  static const Tree tree = humanoid_tree();
  Case c{tree.skel, {}};
  const Mat4List pose = reference_fk(c.skel, random_pose(g, c.skel, 0.8, 0.8));
  for (int e : tree.effectors) {
    Target t;
    t.bone = e;
    t.position = tail_of(pose[e], c.skel.length(e));
    c.targets.push_back(t);
  }
  return c;
}

Case hinge_6d_case(Rng& g) {
  Case c{hinge7(), {}};
  const Mat4List pose = reference_fk(c.skel, random_pose(g, c.skel, 0, 0));  // within the limits
  Target t;
  t.bone = 6;
  t.position = tail_of(pose[6], c.skel.length(6));
  t.use_rotation = true;
  t.rotation = polar_rotation(pose[6].topLeftCorner<3, 3>());
  c.targets.push_back(t);
  return c;
}

constexpr int kCases = 50;

}  // namespace

class Convergence : public ::testing::TestWithParam<Method> {};

TEST_P(Convergence, RandomChains) {
  const int ok = successes(GetParam(), chain_case, kCases, 501, "chain 5-8 bones");
  EXPECT_GE(ok, GetParam() == Method::Pinv ? 48 : 50);
}

TEST_P(Convergence, TreeFourTargets) {
  const int ok = successes(GetParam(), tree_case, kCases, 502, "tree, 4 targets");
  EXPECT_GE(ok, GetParam() == Method::Pinv ? 48 : 50);
}

// Position + rotation goals on the limited 7-hinge chain. From rest, a local method can stop in a
// local minimum at the limits (more iterations do not help there); seeded restarts get out of them.
TEST_P(Convergence, SixDofGoalsOnSevenDofHingeChain) {
  const int ok = successes(GetParam(), hinge_6d_case, kCases, 503, "7-DOF hinges, 6D goal");
  EXPECT_GE(ok, GetParam() == Method::Dls ? 47 : 40);
  const int with_restarts = successes(GetParam(), hinge_6d_case, kCases, 503, "7-DOF hinges, 6D, restarts=5", 5);
  EXPECT_GE(with_restarts, ok);
  EXPECT_GE(with_restarts, 47);
  // The defaults restart on their own: every case of the 200 that restarts = 0 leaves, but at most 2.
  const int plain = successes(GetParam(), hinge_6d_case, 200, 504, "7-DOF hinges, 6D, restarts=0", 0);
  const int defaults = successes(GetParam(), hinge_6d_case, 200, 504, "7-DOF hinges, 6D, defaults", -1);
  EXPECT_LT(plain, 195) << "the start alone should fail some";
  EXPECT_GE(defaults, 198);
}

INSTANTIATE_TEST_SUITE_P(Methods, Convergence, ::testing::Values(Method::Pinv, Method::Dls, Method::Lm),
                         [](const ::testing::TestParamInfo<Method>& i) { return std::string(pinvik::method_name(i.param)); });

// A goal already met: no iteration, the input basis comes back unchanged.
TEST(Solve, GoalAlreadyMet) {
  Rng g(504);
  const Skeleton s = random_chain(g, 5);
  const Mat4List basis = random_pose(g, s, 1.0, 1.0);
  const Mat4List pose = reference_fk(s, basis);
  Target t;
  t.bone = 4;
  t.position = tail_of(pose[4], s.length(4));
  for (Method m : iterative_methods()) {
    const Result r = pinvik::solve(s, basis, {t}, options_for(m));
    EXPECT_TRUE(r.converged);
    EXPECT_EQ(r.iterations, 0) << pinvik::method_name(m);
    for (int b = 0; b < 5; ++b) EXPECT_LE((r.basis[b] - basis[b]).cwiseAbs().maxCoeff(), 1e-12);
  }
}

// Redundancy: a 6-ball-joint chain and one position goal. With rest_weight > 0 the null-space term
// pulls the solution towards the rest pose: H = sum beta (theta - theta0)^2 (beta = 1, theta0 = rest
// angles = 0), computed from the swing-twist angles of the result, ends lower than without it.
TEST(Redundancy, RestWeightLowersDistanceToRest) {
  for (Method m : {Method::Pinv, Method::Dls, Method::Lm}) {
    Rng g(505);
    int better = 0, N = 30;
    double sum0 = 0, sum1 = 0;
    for (int i = 0; i < N; ++i) {
      const Skeleton s = random_chain(g, 6);
      const Mat4List pose = reference_fk(s, random_pose(g, s, 0.7, 0.7));
      Target t;
      t.bone = 5;
      t.position = tail_of(pose[5], s.length(5));
      Options plain = options_for(m);
      Options rest = plain;
      rest.rest_weight = 0.5;
      const Result r0 = pinvik::solve(s, identity_basis(6), {t}, plain);
      const Result r1 = pinvik::solve(s, identity_basis(6), {t}, rest);
      double H0 = 0, H1 = 0;
      for (int b = 0; b < 6; ++b) {
        H0 += basis_angles(r0.basis[b]).squaredNorm();
        H1 += basis_angles(r1.basis[b]).squaredNorm();
      }
      // The core's own H agrees with the one computed here.
      pinvik::Problem P(s, r1.basis, {t}, rest);
      EXPECT_NEAR(P.secondary(P.initial_theta()), H1, 1e-9 * (1 + H1));
      EXPECT_TRUE(r0.converged);
      better += H1 < H0 && r1.converged && r1.residuals[0] <= rest.tolerance;
      sum0 += H0, sum1 += H1;
    }
    std::printf("[   REST   ] %-4s H lower and goal reached with rest_weight in %d/%d cases, mean H %.4f -> %.4f\n",
                pinvik::method_name(m), better, N, sum0 / N, sum1 / N);
    EXPECT_GE(better, 29) << pinvik::method_name(m);
    EXPECT_LT(sum1, sum0) << pinvik::method_name(m);
  }
}

// A preferred pose other than rest: the rest objective pulls towards it instead.
TEST(Redundancy, PreferredPoseIsTheRestObjective) {
  Rng g(506);
  int closer = 0, N = 20;
  for (int i = 0; i < N; ++i) {
    const Skeleton s = random_chain(g, 6);
    const Mat4List preferred = random_pose(g, s, 0.5, 0.5);
    const Mat4List pose = reference_fk(s, random_pose(g, s, 0.7, 0.7));
    Target t;
    t.bone = 5;
    t.position = tail_of(pose[5], s.length(5));
    Options plain;
    Options pref = plain;
    pref.rest_weight = 0.5;
    pref.preferred = preferred;
    const Result r0 = pinvik::solve(s, identity_basis(6), {t}, plain);
    const Result r1 = pinvik::solve(s, identity_basis(6), {t}, pref);
    double H0 = 0, H1 = 0;
    for (int b = 0; b < 6; ++b) {
      H0 += (basis_angles(r0.basis[b]) - basis_angles(preferred[b])).squaredNorm();
      H1 += (basis_angles(r1.basis[b]) - basis_angles(preferred[b])).squaredNorm();
    }
    closer += H1 < H0 && r1.converged;
  }
  EXPECT_GE(closer, 18);
}

// Problem::evaluate skips work it has done (same theta, same goals, same basis above the DOFs); what
// it then reports must still be what a fresh Problem reports: after set_goal, after basis_for of another
// theta, and after a reset that moves a bone above every DOF.
TEST(Problem, EvaluateAfterChangesIsWhatAFreshProblemGives) {
  Rng g(611);
  const Skeleton s = random_chain(g, 4);
  Target t;
  t.bone = 3;
  t.chain = 2;  // bones 2 and 3 move; 0 and 1 sit above every DOF
  t.position = random_vec(g, 1.0);
  Mat4List basis = random_pose(g, s, 0.5, 0.5);
  const Options opt = options_for(Method::Dls);
  pinvik::Problem P(s, basis, {t}, opt);
  VecX theta = P.initial_theta();
  const auto expect_fresh = [&](const Mat4List& b, const Target& goal, const VecX& th, const char* what) {
    pinvik::Problem fresh(s, b, {goal}, opt);
    fresh.evaluate(th);
    P.evaluate(th);
    EXPECT_EQ(P.effector(0), fresh.effector(0)) << what;
    EXPECT_EQ(P.position_error(0), fresh.position_error(0)) << what;
  };
  P.evaluate(theta);
  t.position = random_vec(g, 1.0);
  P.set_goal(0, t.position, nullptr);
  expect_fresh(basis, t, theta, "after set_goal");
  VecX other = theta;
  other.array() += 0.3;
  P.basis_for(other);  // turns the working rotations to another theta, without FK
  expect_fresh(basis, t, theta, "after basis_for of another theta");
  basis[0] = random_pose(g, s, 0.5, 0.5)[0];  // the bone above every DOF moves
  P.reset(basis);
  expect_fresh(basis, t, P.initial_theta(), "after a reset that moves the root");
}
