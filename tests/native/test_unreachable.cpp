// Unreachable and singular goals: far beyond reach, exactly at reach, at the chain root, solves that
// start in a straight (singular) configuration, and chains pulled out of reach that keep their bends.
#include "rigs.hpp"

using namespace rigs;
using pinvik::Options;
using pinvik::Result;

namespace {

const std::vector<double> kLengths{0.5, 0.7, 0.4, 0.6};
constexpr double kReach = 2.2;  // sum of kLengths; straight connected chain from the origin

Target tip_target(const Vec3& goal) {
  Target t;
  t.bone = 3;
  t.position = goal;
  return t;
}

// A direction at least `min_angle` away from the chain's rest axis (+Y) and from -Y.
Vec3 off_axis_direction(Rng& g, double min_angle) {
  Vec3 d;
  do d = random_unit(g);
  while (std::abs(d.y()) > std::cos(min_angle));
  return d;
}

// A connected chain with bent rest (so its start is not singular), reach = sum of lengths.
Skeleton bent_chain(Rng& g) {
  std::vector<int> parents{-1, 0, 1, 2};
  Mat4List rest;
  Mat4 M = Mat4::Identity();
  for (int i = 0; i < 4; ++i) {
    if (i > 0) M = M * affine(axis_angle(random_unit(g), 0.4), Vec3(0, kLengths[i - 1], 0));
    rest.push_back(M);
  }
  return Skeleton(parents, rest, kLengths);
}

void expect_aimed_at(const Skeleton& s, const Result& r, const Vec3& goal, const std::string& label) {
  const Mat4List pose = reference_fk(s, r.basis);
  const Vec3 root = head_of(pose[0]);
  const Vec3 eff = tail_of(pose[3], s.length(3));
  const double D = (goal - root).norm();
  const double dist = (eff - goal).norm();
  EXPECT_NEAR(dist, D - kReach, 1e-3 * (D - kReach)) << label;
  EXPECT_NEAR(r.residuals[0], dist, 1e-9) << label;
  // The chain points at the goal: every joint close to the root -> goal ray (a chain bent enough to
  // leave it by 5% of the reach falls short by more than the 1e-3 above).
  const Vec3 u = (goal - root) / D;
  for (int b = 0; b < 4; ++b) {
    const Vec3 p = tail_of(pose[b], s.length(b)) - root;
    EXPECT_LE((p - u * u.dot(p)).norm(), 0.05 * kReach) << label << " bone " << b << " off the line";
    EXPECT_GT(u.dot(p), 0) << label;
  }
}

}  // namespace

class Unreachable : public ::testing::TestWithParam<Method> {};

// CORE BUG (reported) for pinv: near the straight singular configuration the undamped step is huge,
// the line search gives up and the chain stops bent, 0.2-3% short of the best reach.
TEST_P(Unreachable, FarGoalAimsTheStraightChain) {
  Rng g(601);
  const Skeleton straight = straight_chain(kLengths);
  for (int i = 0; i < 6; ++i) {
    const bool bent = i % 2 == 1;
    const Skeleton s = bent ? bent_chain(g) : straight;
    const Vec3 goal = off_axis_direction(g, 0.2) * uniform(g, 2.0, 4.0) * kReach;
    const Result r = pinvik::solve(s, identity_basis(4), {tip_target(goal)}, options_for(GetParam()));
    EXPECT_FALSE(r.converged);
    ASSERT_TRUE(all_finite(r));
    expect_aimed_at(s, r, goal, std::string(pinvik::method_name(GetParam())) + (bent ? " bent" : " straight") +
                                    " case " + std::to_string(i));
  }
}

// Exactly at reach: the only solution is the straight chain, where J is singular.
TEST_P(Unreachable, GoalExactlyAtReach) {
  Rng g(602);
  const Skeleton s = straight_chain(kLengths);
  for (int i = 0; i < 5; ++i) {
    const Vec3 goal = off_axis_direction(g, 0.2) * kReach;
    const Result r = pinvik::solve(s, identity_basis(4), {tip_target(goal)}, options_for(GetParam()));
    ASSERT_TRUE(all_finite(r));
    const Vec3 eff = tail_of(reference_fk(s, r.basis)[3], s.length(3));
    EXPECT_LE((eff - goal).norm(), 1e-3 * kReach) << pinvik::method_name(GetParam()) << " case " << i;
  }
}

// The goal at the chain's root, from the straight rest (the error points along the chain).
TEST_P(Unreachable, GoalAtChainRoot) {
  const Skeleton s = straight_chain(kLengths);
  for (int chain : {0, 2}) {
    Target t = tip_target(Vec3::Zero());
    t.chain = chain;
    if (chain == 2) t.position = Vec3(0, kLengths[0] + kLengths[1], 0);  // head of bone 2
    const Result r = pinvik::solve(s, identity_basis(4), {t}, options_for(GetParam()));
    ASSERT_TRUE(all_finite(r));
    const Vec3 eff = tail_of(reference_fk(s, r.basis)[3], s.length(3));
    EXPECT_NEAR(r.residuals[0], (eff - t.position).norm(), 1e-9);
    EXPECT_LE(r.residuals[0], (Vec3(0, kReach, 0) - t.position).norm() + 1e-12);  // never worse than the start
    for (const Mat4& m : r.basis) EXPECT_NEAR((m.topLeftCorner<3, 3>().determinant()), 1.0, 1e-9);
  }
}

// Straight (singular) start, reachable goal off the chain's axis: converges.
TEST_P(Unreachable, SingularStartReachableGoalConverges) {
  Rng g(603);
  const Skeleton s = straight_chain(kLengths);
  for (int i = 0; i < 10; ++i) {
    const Vec3 goal = off_axis_direction(g, 0.2) * uniform(g, 0.3, 0.95) * kReach;
    const Result r = pinvik::solve(s, identity_basis(4), {tip_target(goal)}, options_for(GetParam()));
    EXPECT_TRUE(r.converged) << pinvik::method_name(GetParam()) << " case " << i << " residual " << r.residuals[0];
    const Vec3 eff = tail_of(reference_fk(s, r.basis)[3], s.length(3));
    EXPECT_LE((eff - goal).norm(), 1e-5);
  }
}

// Straight start and a goal on the chain's own axis (ahead of the tip, or behind the root): J^T e = 0,
// so no Jacobian step moves. The solve stays finite and no worse; seeded restarts reach the goal.
TEST_P(Unreachable, GoalOnTheStraightChainsAxis) {
  const Skeleton s = straight_chain(kLengths);
  for (double y : {0.5 * kReach, -0.4 * kReach}) {
    const Target t = tip_target(Vec3(0, y, 0));
    Options opt = options_for(GetParam());
    const Result r = pinvik::solve(s, identity_basis(4), {t}, opt);
    ASSERT_TRUE(all_finite(r));
    EXPECT_LE(r.residuals[0], std::abs(kReach - y) + 1e-12);
    opt.restarts = 4;
    opt.seed = 11;
    const Result rr = pinvik::solve(s, identity_basis(4), {t}, opt);
    EXPECT_TRUE(rr.converged) << pinvik::method_name(GetParam()) << " y " << y << " residual " << rr.residuals[0];
  }
}

// Far goals for all four limbs of the tree at once: finite, not converged, no worse than the start.
TEST_P(Unreachable, TreeAllTargetsFar) {
  Rng g(604);
  const Tree tree = humanoid_tree();
  std::vector<Target> targets;
  const Mat4List rest_pose = reference_fk(tree.skel, identity_basis(tree.skel.bone_count()));
  double start = 0;
  for (int e : tree.effectors) {
    Target t;
    t.bone = e;
    t.position = random_unit(g) * 10.0;
    start += (tail_of(rest_pose[e], tree.skel.length(e)) - t.position).squaredNorm();
    targets.push_back(t);
  }
  const Result r = pinvik::solve(tree.skel, identity_basis(tree.skel.bone_count()), targets, options_for(GetParam()));
  EXPECT_FALSE(r.converged);
  ASSERT_TRUE(all_finite(r));
  double end = 0;
  for (double v : r.residuals) end += v * v;
  EXPECT_LT(end, start);
}

// A bent chain pulled out of reach along the way it points reaches the point two tolerances inside its
// best reach (the goal is solved inset, Problem::inset_goals) in few steps, still bent. Reaching for the
// best reach itself drove it straight in slow steps, where rounding and overshoot decide the way a
// joint bends when the goal comes back (see the hinge below).
TEST_P(Unreachable, APulledChainStopsTwoTolerancesShortOfItsBestReachStillBent) {
  Rng g(1203);
  for (int i = 0; i < 20; ++i) {
    const Skeleton s = bent_chain(g);
    const Mat4List basis = identity_basis(4), pose0 = reference_fk(s, basis);
    const Vec3 root = head_of(pose0[0]), tip = tail_of(pose0[3], s.length(3));
    const Vec3 goal = root + (tip - root).normalized() * kReach * uniform(g, 1.05, 2.0);
    Options opt = options_for(GetParam());
    opt.max_iterations = 500;
    const Result r = pinvik::solve(s, basis, {tip_target(goal)}, opt);
    const std::string at = "case " + std::to_string(i) + " " + pinvik::method_name(GetParam());
    EXPECT_FALSE(r.converged) << at;
    EXPECT_LT(r.iterations, 100) << at << ": the inset goal is reached";
    EXPECT_NEAR(r.residuals[0], (goal - root).norm() - kReach + 2 * opt.tolerance, opt.tolerance) << at;
    const Mat4List pose = reference_fk(s, r.basis);
    double most = 0.0;
    for (int b = 1; b < 4; ++b)
      most = std::max(most, Vec3(pose[b - 1].block<3, 1>(0, 1)).normalized().cross(Vec3(pose[b].block<3, 1>(0, 1)).normalized()).norm());
    EXPECT_GT(most, 1e-3) << at << ": the chain went straight";
  }
}

// A knee that only bends about its X axis (Rigify's legs lock Y and Z), or its Z axis, stretched out of
// reach while its goal sways sideways and brought back, keeps to the side of straight it bent to on
// every frame, whichever side that was. Reaching for the straight leg, the steps overshot through
// straight (from 0.8 degrees to the other side) and the knee came back bent backwards; with the goal
// inset but the knee free, the hip's sideways error still swung it across on 6 of these 20 legs (dls);
// with the knee bounded out of reach only, the first frame back in reach bent a Z knee across (1 of 20).
static void expect_hinge_keeps_its_side(Method method, int axis, unsigned seed) {
  Rng g(seed);
  for (int i = 0; i < 20; ++i) {
    Skeleton s = straight_chain({0.5, 0.45});
    pinvik::JointSettings hinge;
    hinge.lock = {axis != 0, true, axis != 2};
    s.set_ik(1, hinge);
    Mat4List basis = identity_basis(2);
    const double knee = (i % 2 ? 1 : -1) * uniform(g, 0.2, 1.0);
    basis[1] = affine(axis_angle(Vec3::Unit(axis), knee), Vec3::Zero());
    const Vec3 dir = random_unit(g), side = dir.unitOrthogonal();
    std::vector<Vec3> positions;
    const int frames = 40;
    for (int f = 0; f < frames; ++f) {  // 0.75 of the reach out to 1.4 and back, swaying sideways
      const double d = 0.95 * (0.75 + 0.65 * std::sin(M_PI * f / (frames - 1)));
      positions.push_back(d * (dir + 0.1 * std::sin(0.3 * f) * side).normalized());
    }
    Target t;
    t.bone = 1;
    t.chain = 2;
    const pinvik::SequenceResult r = pinvik::solve_sequence(s, basis, {t}, positions, {}, options_for(method));
    const std::string at = "case " + std::to_string(i) + " " + pinvik::method_name(method) + " axis " +
                           std::to_string(axis);
    EXPECT_TRUE(r.converged.front() && r.converged.back()) << at;
    EXPECT_FALSE(r.converged[frames / 2]) << at << ": the middle frames are out of reach";
    const auto bend = [&](int f) {  // about X: R_x(x) e_y = (0, cos x, sin x); about Z: (-sin z, cos z, 0)
      const Mat4& m = r.basis[static_cast<size_t>(f) * 2 + 1];
      return axis == 0 ? std::atan2(m(2, 1), m(1, 1)) : std::atan2(-m(0, 1), m(1, 1));
    };
    for (int f = 0; f < frames; ++f) EXPECT_GT(bend(f) * knee, 0) << at << " frame " << f << ": bent the other way";
  }
}

TEST_P(Unreachable, AHingeStretchedOutOfReachComesBackBentTheWayItWas) {
  expect_hinge_keeps_its_side(GetParam(), 0, 1207);
  expect_hinge_keeps_its_side(GetParam(), 2, 1209);
}

// Targets that share bones, all out of reach, settle where the error to their real goals is least:
// no small turn of any bone lowers it (lm, which converges there; 6e-3 per rad at most here). With
// each goal moved inside its own chain's reach, as a lone target's is, they settled on another
// compromise, by how far each lay out (0.8-3.4 per rad; pinv's worst target on the 300-bone tree of
// bench/tree_solve.py ended 1.97 from its goal against 1.59).
TEST(Unreachable, SharedChainsOutOfReachSettleWhereTheirRealErrorIsLeast) {
  Rng g(1211);
  const Tree tree = humanoid_tree();
  const int n = tree.skel.bone_count();
  for (int i = 0; i < 6; ++i) {
    std::vector<Target> targets;
    for (int e : tree.effectors) {
      Target t;
      t.bone = e;
      t.position = Vec3(0, 0, 1.0) + random_unit(g) * uniform(g, 2.5, 4.0);
      t.weight = uniform(g, 0.5, 2.0);
      targets.push_back(t);
    }
    Options opt = options_for(Method::Lm);
    opt.max_iterations = 2000;
    opt.restarts = 0;
    const Result r = pinvik::solve(tree.skel, identity_basis(n), targets, opt);
    ASSERT_TRUE(all_finite(r));
    const auto error = [&](const Mat4List& basis) {
      const Mat4List pose = reference_fk(tree.skel, basis);
      double sum = 0;
      for (const Target& t : targets) sum += t.weight * t.weight * (effector_point(tree.skel, pose, t) - t.position).squaredNorm();
      return sum;
    };
    const double f = error(r.basis), h = 1e-5;
    double steepest = 0;
    for (int b = 0; b < n; ++b)
      for (int axis = 0; axis < 3; ++axis)
        for (double sign : {1.0, -1.0}) {
          Mat4List turned = r.basis;
          turned[b].topLeftCorner<3, 3>() = turned[b].topLeftCorner<3, 3>() * axis_angle(Vec3::Unit(axis), sign * h);
          steepest = std::max(steepest, (f - error(turned)) / h);
        }
    EXPECT_LT(steepest, 5e-2) << "case " << i << ": a turn lowers the error by " << steepest << " per rad";
  }
}

// Two hinged legs that share no bone, solved as one system (split_groups off): each is a lone target
// for its own chain, so each goal out of reach is inset and each knee keeps its side, as when the legs
// are solved apart. (With the inset kept for problems of one target, a leg solved beside another went
// to the old straight reach and came back bent either way.)
TEST_P(Unreachable, HingedLegsSolvedAsOneSystemKeepTheirSidesToo) {
  Rng g(1217);
  for (int i = 0; i < 10; ++i) {
    std::vector<BoneSpec> bones{{-1, {0, 0, 1.0}, {0, 0, 1.1}}};
    for (double side : {1.0, -1.0}) {
      const int top = static_cast<int>(bones.size());
      bones.push_back({0, {0.1 * side, 0, 1.0}, {0.1 * side, 0, 0.5}});
      bones.push_back({top, {0.1 * side, 0, 0.5}, {0.1 * side, 0, 0.05}});
    }
    Skeleton s = skeleton_from(bones);
    pinvik::JointSettings hinge;
    hinge.lock = {false, true, true};
    s.set_ik(2, hinge);
    s.set_ik(4, hinge);
    Mat4List basis = identity_basis(5);
    double knee[2];
    for (int leg = 0; leg < 2; ++leg) {
      knee[leg] = ((i + leg) % 2 ? 1 : -1) * uniform(g, 0.2, 1.0);
      basis[2 + 2 * leg] = affine(axis_angle(Vec3::UnitX(), knee[leg]), Vec3::Zero());
    }
    std::vector<Target> targets(2);
    std::vector<Vec3> positions;
    const int frames = 30;
    const Vec3 dir[2] = {Vec3(0.1, 0.2, -1).normalized(), Vec3(-0.1, -0.3, -1).normalized()};
    for (int f = 0; f < frames; ++f)
      for (int leg = 0; leg < 2; ++leg) {  // 0.75 of the reach out to 1.4 and back
        const double d = 0.95 * (0.75 + 0.65 * std::sin(M_PI * f / (frames - 1)));
        positions.push_back(Vec3((leg ? -0.1 : 0.1), 0, 1.0) + d * (dir[leg] + 0.1 * std::sin(0.3 * f) * Vec3::UnitX()).normalized());
      }
    for (int leg = 0; leg < 2; ++leg) targets[leg].bone = 2 + 2 * leg, targets[leg].chain = 2;
    Options opt = options_for(GetParam());
    opt.split_groups = false;
    const pinvik::SequenceResult r = pinvik::solve_sequence(s, basis, targets, positions, {}, opt);
    const std::string at = "case " + std::to_string(i) + " " + pinvik::method_name(GetParam());
    EXPECT_FALSE(r.converged[frames / 2]) << at << ": the middle frames are out of reach";
    for (int f = 0; f < frames; ++f)
      for (int leg = 0; leg < 2; ++leg) {
        const Mat4& m = r.basis[static_cast<size_t>(f) * 5 + 2 + 2 * leg];
        EXPECT_GT(std::atan2(m(2, 1), m(1, 1)) * knee[leg], 0) << at << " frame " << f << " leg " << leg;
      }
  }
}

// The hinge's bound leaves room for the inset goal on a long limb too (a rig in millimetres): held a
// milliradian short of straight, a 900-unit leg stopped about 1e-4 short of its reach, ten tolerances
// where the inset is two.
TEST_P(Unreachable, ALongHingedLimbPulledOutOfReachStillStopsTwoTolerancesShort) {
  Rng g(1213);
  for (int i = 0; i < 10; ++i) {
    Skeleton s = straight_chain({450.0, uniform(g, 300.0, 500.0)});
    pinvik::JointSettings hinge;
    hinge.lock = {false, true, true};
    s.set_ik(1, hinge);
    Mat4List basis = identity_basis(2);
    basis[1] = affine(axis_angle(Vec3::UnitX(), (i % 2 ? 1 : -1) * uniform(g, 0.2, 1.0)), Vec3::Zero());
    const Mat4List pose0 = reference_fk(s, basis);
    const Vec3 root = head_of(pose0[0]), tip = tail_of(pose0[1], s.length(1));
    const double reach = s.length(0) + s.length(1);
    const Vec3 goal = root + (tip - root).normalized() * reach * uniform(g, 1.05, 2.0);
    Options opt = options_for(GetParam());
    opt.max_iterations = 500;
    Target t;
    t.bone = 1;
    t.chain = 2;
    t.position = goal;
    const Result r = pinvik::solve(s, basis, {t}, opt);
    const std::string at = "case " + std::to_string(i) + " " + pinvik::method_name(GetParam());
    EXPECT_NEAR(r.residuals[0], (goal - root).norm() - reach + 2 * opt.tolerance, opt.tolerance) << at;
  }
}

// A hinge near straight keeps its side only while that still reaches: a planar arm whose shoulder's
// limits leave only the other bend for its goal bends that way (the solve runs again with the knee free).
TEST_P(Unreachable, AHingeNearStraightBendsTheOtherWayWhereOnlyThatReaches) {
  Rng g(1219);
  for (int i = 0; i < 10; ++i) {
    Skeleton s = straight_chain({0.5, 0.45});
    pinvik::JointSettings shoulder, elbow;
    shoulder.lock = {true, true, false};
    shoulder.use_limit = {false, false, true};
    shoulder.min = Vec3(0, 0, -0.2);
    shoulder.max = Vec3(0, 0, 0.2);
    elbow.lock = {true, true, false};
    s.set_ik(0, shoulder);
    s.set_ik(1, elbow);
    const double side = i % 2 ? 1.0 : -1.0, want = -side * uniform(g, 0.6, 1.2);
    Mat4List goal_basis = identity_basis(2);
    goal_basis[0] = affine(axis_angle(Vec3::UnitZ(), uniform(g, -0.15, 0.15)), Vec3::Zero());
    goal_basis[1] = affine(axis_angle(Vec3::UnitZ(), want), Vec3::Zero());
    Target t;
    t.bone = 1;
    t.chain = 2;
    t.position = tail_of(reference_fk(s, goal_basis)[1], s.length(1));
    Mat4List basis = identity_basis(2);
    basis[1] = affine(axis_angle(Vec3::UnitZ(), side * uniform(g, 0.01, 0.08)), Vec3::Zero());
    const Result r = pinvik::solve(s, basis, {t}, options_for(GetParam()));
    const std::string at = "case " + std::to_string(i) + " " + pinvik::method_name(GetParam());
    EXPECT_TRUE(r.converged) << at << ": misses by " << r.residuals[0];
    const Mat4& m = r.basis[1];
    EXPECT_LT(std::atan2(-m(0, 1), m(1, 1)) * side, 0) << at << ": the elbow kept its side";
  }
}

// The inset's edge cases give finite poses and residuals to the real goals (the inset goals put back):
// a tolerance wider than the chain (no point lies the inset inside its reach), a zero-length hinge, a
// goal at the chain's root. (Left inset, the residuals were reported to the moved goals: 6 failures.)
TEST_P(Unreachable, InsetEdgeCasesStayFinite) {
  for (const std::vector<double>& lengths : {std::vector<double>{0.1, 0.1}, {0.3, 0.0, 0.2}}) {
    Skeleton s = straight_chain(lengths);
    pinvik::JointSettings hinge;
    hinge.lock = {false, true, true};
    for (int b = 1; b < s.bone_count(); ++b) s.set_ik(b, hinge);
    Mat4List basis = identity_basis(s.bone_count());
    basis.back() = affine(axis_angle(Vec3::UnitX(), 0.05), Vec3::Zero());
    for (double tolerance : {1e-5, 0.5}) {
      const Vec3 root = head_of(reference_fk(s, basis)[0]);
      for (const Vec3& goal : {Vec3(root + Vec3(0.0, 5.0, 1.0)), root}) {
        Target t;
        t.bone = s.bone_count() - 1;
        t.chain = s.bone_count();
        t.position = goal;
        Options opt = options_for(GetParam());
        opt.tolerance = tolerance;
        const Result r = pinvik::solve(s, basis, {t}, opt);
        ASSERT_TRUE(all_finite(r)) << pinvik::method_name(GetParam()) << " tolerance " << tolerance;
        // The reported residual is to the real goal, not the inset one.
        const Vec3 tip = tail_of(reference_fk(s, r.basis).back(), s.length(s.bone_count() - 1));
        EXPECT_NEAR(r.residuals[0], (tip - goal).norm(), 1e-12);
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Methods, Unreachable, ::testing::Values(Method::Pinv, Method::Dls, Method::Lm),
                         [](const ::testing::TestParamInfo<Method>& i) { return std::string(pinvik::method_name(i.param)); });

// The fuzz sweep's hang: a 60-bone rig, an unreachable goal and restarts = 10000 ran for 25 s. The
// iteration budget bounds the first run and all restarts together. A goal beyond the chain's reach
// does not restart at all (no restart can reach it); one within reach that limits keep out of it
// restarts until the budget is spent.
TEST(Unreachable, RestartsStayWithinTheIterationBudget) {
  Skeleton s = straight_chain(std::vector<double>(60, 0.1));
  Target t;
  t.bone = 59;
  t.position = Vec3(100, 0, 0);
  pinvik::Options opt;
  opt.restarts = 10000;
  pinvik::Result r = pinvik::solve(s, identity_basis(60), {t}, opt);
  EXPECT_EQ(r.iterations, opt.max_iterations);  // beyond reach: no restarts
  EXPECT_LT(r.residuals[0], 100.0 - 6.0 + 0.1);  // near the straight chain aimed at the goal (94)
  pinvik::JointSettings stiff;  // every bone may bend by 0.01 rad at most: (3, 3, 0) is in reach, not allowed
  stiff.use_limit = {true, true, true};
  stiff.min = Vec3::Constant(-0.01);
  stiff.max = Vec3::Constant(0.01);
  for (int b = 0; b < 60; ++b) s.set_ik(b, stiff);
  t.position = Vec3(3, 3, 0);
  r = pinvik::solve(s, identity_basis(60), {t}, opt);
  EXPECT_FALSE(r.converged);
  EXPECT_GT(r.iterations, opt.max_iterations);  // it did restart
  EXPECT_LE(r.iterations, opt.iteration_budget);
  opt.iteration_budget = 250;
  EXPECT_LE(pinvik::solve(s, identity_basis(60), {t}, opt).iterations, 250);
}

// A 300-bone tree with 40 rotation goals out of reach of its limits: an iteration costs a thousand times
// a 7-DOF chain's, and twenty restarts made a solve take 18 s (dls) to 82 s (pinv). The restart budget
// counts rows x DOFs per iteration and bounds everything a unit does beyond its first run (restarts,
// setting unreachable targets aside), so such a tree spends about what a small chain's restarts cost;
// 0 leaves the first run alone.
TEST(Unreachable, RestartBudgetCountsTheWorkOfAnIteration) {
  Rng g(910);
  std::vector<int> parents{-1};
  for (int b = 1; b < 120; ++b) parents.push_back(uniform_int(g, 0, b - 1));
  Mat4List rest;
  for (int b = 0; b < 120; ++b) {  // each bone's head at its parent's tail, turned at random
    const int p = parents[b];
    const Mat3 R = p < 0 ? Mat3::Identity() : Mat3(rest[p].topLeftCorner<3, 3>() * random_rotation(g));
    rest.push_back(affine(R, p < 0 ? Vec3::Zero() : tail_of(rest[p], 0.3)));
  }
  Skeleton s(parents, rest, std::vector<double>(120, 0.3));
  pinvik::JointSettings limited;
  limited.use_limit = {true, true, true};
  limited.min = Vec3::Constant(-1.0);
  limited.max = Vec3::Constant(1.0);
  for (int b = 0; b < s.bone_count(); ++b) s.set_ik(b, limited);
  std::vector<char> has_child(s.bone_count(), 0);
  for (int b = 1; b < s.bone_count(); ++b) has_child[parents[b]] = 1;
  std::vector<Target> targets;
  for (int b = 0; b < s.bone_count() && targets.size() < 16; ++b) {
    if (has_child[b]) continue;
    Target t;
    t.bone = b;
    t.position = random_vec(g, 2.0);
    t.rotation = random_rotation(g);
    t.use_rotation = true;
    targets.push_back(t);
  }
  pinvik::Options opt;
  opt.restarts = 20;
  pinvik::Options none = opt;  // the first run alone: nothing beyond it
  none.restart_budget = 0;
  const pinvik::Result first = pinvik::solve(s, identity_basis(s.bone_count()), targets, none);
  EXPECT_EQ(first.iterations, opt.max_iterations);
  pinvik::Problem P(s, identity_basis(s.bone_count()), targets, opt);
  const double work = static_cast<double>(P.row_count()) * P.dof_count();
  ASSERT_GT(work * opt.max_iterations * opt.restarts, opt.restart_budget);  // the budget binds, not the count
  const pinvik::Result r = pinvik::solve(s, identity_basis(s.bone_count()), targets, opt);
  EXPECT_FALSE(r.converged);
  EXPECT_GT(r.iterations, first.iterations);  // it did more: restarts, targets set aside
  EXPECT_LE(r.iterations, first.iterations + opt.restart_budget / work);
  none.restarts = 0;
  EXPECT_EQ(pinvik::solve(s, identity_basis(s.bone_count()), targets, none).iterations, first.iterations);
}

// A goal nearer the root than the longest segment less the others (a short upper arm, a long forearm):
// out of reach from the inside, so no restart runs either. The limb folds as near as it can; a goal
// just outside that inner radius is reached.
TEST(Unreachable, GoalInsideTheInnerReachDoesNotRestart) {
  Skeleton s = straight_chain({0.2, 1.0});  // every effector point lies 0.8 to 1.2 from the root
  Mat4List basis = identity_basis(2);
  basis[1].topLeftCorner<3, 3>() = axis_angle(Vec3::UnitX(), 2.0);  // bent, not singular
  Target t;
  t.bone = 1;
  t.chain = 2;
  for (Method m : {Method::Dls, Method::Lm}) {
    Options opt = options_for(m);
    opt.restarts = 50;
    t.position = Vec3(0.0, 0.1, 0.25);  // 0.27 from the root
    const Result r = pinvik::solve(s, basis, {t}, opt);
    EXPECT_FALSE(r.converged);
    EXPECT_LE(r.iterations, opt.max_iterations) << pinvik::method_name(m);  // the first run only
    EXPECT_NEAR(tail_of(reference_fk(s, r.basis)[1], 1.0).norm(), 0.8, 1e-3) << pinvik::method_name(m);
    t.position = Vec3(0.0, 0.3, 0.8);  // 0.85: reachable
    EXPECT_TRUE(pinvik::solve(s, basis, {t}, opt).converged) << pinvik::method_name(m);
  }
}
