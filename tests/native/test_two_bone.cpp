// The closed-form two-bone method ('analytic'): reachable goals in one iteration, straight aimed limb
// out of reach, bending again as at rest when the goal comes back, agreement with dls, the pole's bend
// plane, and refusal of longer chains.
#include "rigs.hpp"

using namespace rigs;
using pinvik::Options;
using pinvik::Result;

namespace {

// Two connected bones with a random rest bend, or (sub = true) the last two bones of a 3-bone chain
// whose first bone has a random basis.
struct Limb {
  Skeleton skel;
  Mat4List basis;
  int upper, lower;
};
Limb random_limb(Rng& g, bool sub) {
  Skeleton s = random_chain(g, sub ? 3 : 2, 0.6, 0.0);
  Mat4List basis = identity_basis(s.bone_count());
  if (sub) basis[0] = trs(random_vec(g, 0.3), random_rotation(g), Vec3::Constant(uniform(g, 0.8, 1.2)));
  const int lower = s.bone_count() - 1;
  return Limb{s, basis, lower - 1, lower};
}

Target limb_target(const Limb& L, const Vec3& goal) {
  Target t;
  t.bone = L.lower;
  t.chain = 2;
  t.position = goal;
  return t;
}

Options analytic() { return options_for(Method::Analytic); }

struct Joints {
  Vec3 root, elbow, tip;
};
Joints joints(const Limb& L, const Mat4List& basis) {
  const Mat4List pose = reference_fk(L.skel, basis);
  return {head_of(pose[L.upper]), head_of(pose[L.lower]), tail_of(pose[L.lower], L.skel.length(L.lower))};
}

// Armature-space reach of the limb (a scaled parent scales the limb too).
double reach_of(const Limb& L) {
  const Joints j = joints(L, L.basis);
  return (j.elbow - j.root).norm() + (j.tip - j.elbow).norm();
}

// A goal whose distance from the limb's root lies at [lo, hi] of the way from |l1 - l2| to l1 + l2.
Vec3 goal_at(Rng& g, const Limb& L, double lo, double hi) {
  const Joints j = joints(L, L.basis);
  const double l1 = (j.elbow - j.root).norm(), l2 = (j.tip - j.elbow).norm();
  const double dmin = std::abs(l1 - l2), dmax = l1 + l2;
  return j.root + random_unit(g) * (dmin + (dmax - dmin) * uniform(g, lo, hi));
}

}  // namespace

TEST(TwoBone, ReachableGoalsInOneIteration) {
  Rng g(701);
  for (int i = 0; i < 50; ++i) {
    const Limb L = random_limb(g, i % 2 == 1);
    const Vec3 goal = goal_at(g, L, 0.05, 0.95);
    const Result r = pinvik::solve(L.skel, L.basis, {limb_target(L, goal)}, analytic());
    EXPECT_TRUE(r.converged) << "case " << i;
    EXPECT_EQ(r.iterations, 1) << "case " << i;
    EXPECT_LE((joints(L, r.basis).tip - goal).norm(), 1e-5) << "case " << i;
    EXPECT_NEAR(r.residuals[0], (joints(L, r.basis).tip - goal).norm(), 1e-12);
    // Bones outside the chain keep their basis.
    for (int b = 0; b < L.upper; ++b) EXPECT_TRUE(same_bits(r.basis[b], L.basis[b]));
  }
}

// Under a mirrored parent (a negative uniform scale, as Blender's negative sizes) the limb's frame is
// no rotation times a positive scale, so the bend and swing are taken into it as matrices: still exact.
TEST(TwoBone, ReachableGoalsInOneIterationUnderAMirroredParent) {
  Rng g(703);
  for (int i = 0; i < 20; ++i) {
    Limb L = random_limb(g, true);
    L.basis[0] = trs(random_vec(g, 0.3), random_rotation(g), Vec3::Constant(-uniform(g, 0.8, 1.2)));
    const Vec3 goal = goal_at(g, L, 0.05, 0.95);
    const Result r = pinvik::solve(L.skel, L.basis, {limb_target(L, goal)}, analytic());
    EXPECT_TRUE(r.converged) << "case " << i;
    EXPECT_EQ(r.iterations, 1) << "case " << i;
    EXPECT_LE((joints(L, r.basis).tip - goal).norm(), 1e-5) << "case " << i;
  }
}

// Also from a random (non-rest) start pose of the limb.
TEST(TwoBone, ReachableFromRandomStart) {
  Rng g(702);
  for (int i = 0; i < 30; ++i) {
    Limb L = random_limb(g, true);
    const Mat4List start = random_pose(g, L.skel, 1.2, 1.2);
    L.basis[L.upper] = start[L.upper];
    L.basis[L.lower] = start[L.lower];
    const Vec3 goal = goal_at(g, L, 0.05, 0.95);
    const Result r = pinvik::solve(L.skel, L.basis, {limb_target(L, goal)}, analytic());
    EXPECT_TRUE(r.converged) << "case " << i;
    EXPECT_EQ(r.iterations, 1) << "case " << i;
    EXPECT_LE((joints(L, r.basis).tip - goal).norm(), 1e-5);
  }
}

// The axis the lower bone bends about, in the upper bone's frame (unit; zero for a straight limb).
Vec3 bend_axis(const Limb& L, const Mat4List& basis) {
  const Mat4List pose = reference_fk(L.skel, basis);
  const Joints j = joints(L, basis);
  const Vec3 n = (j.elbow - j.root).cross(j.tip - j.elbow);
  const Mat3 R = pinvik::orthonormalize(pose[L.upper].topLeftCorner<3, 3>());
  return n.norm() > 0 ? Vec3(R.transpose() * n.normalized()) : Vec3::Zero();
}

// Beyond reach: the two bones collinear, pointing at the goal.
TEST(TwoBone, OutOfReachGivesStraightLimbAimedAtGoal) {
  Rng g(703);
  for (int i = 0; i < 30; ++i) {
    const Limb L = random_limb(g, i % 2 == 1);
    const double reach = reach_of(L);
    const Joints j0 = joints(L, L.basis);
    const Vec3 goal = j0.root + random_unit(g) * reach * uniform(g, 1.2, 3.0);
    const Result r = pinvik::solve(L.skel, L.basis, {limb_target(L, goal)}, analytic());
    EXPECT_FALSE(r.converged);
    ASSERT_TRUE(all_finite(r));
    const Joints j = joints(L, r.basis);
    const Vec3 u = (goal - j.root).normalized();
    const Vec3 a = (j.elbow - j.root).normalized(), b = (j.tip - j.elbow).normalized();
    EXPECT_LE(a.cross(b).norm(), 1e-6) << "case " << i << ": bones not collinear";
    EXPECT_GT(a.dot(b), 0);
    EXPECT_LE(a.cross(u).norm(), 1e-6) << "case " << i << ": limb not aimed at the goal";
    EXPECT_GT(a.dot(u), 0);
    EXPECT_NEAR((j.tip - goal).norm(), (goal - j.root).norm() - reach, 1e-6 * reach);
  }
}

// A limb straight to within 1e-6 rad bends about its rest axis; bent a hair the other way about it, that
// hair counts with its sign, else the bend came out twice the hair short: 1e-6 rad, on a 180-unit limb
// a miss of about 1e-4, ten tolerances.
TEST(TwoBone, ALimbBentAHairAgainstItsRestAxisStillReachesExactly) {
  Rng g(711);
  for (int i = 0; i < 20; ++i) {
    const Skeleton s = straight_chain({100.0, 80.0});  // straight at rest: it bends about the lower bone's X
    Mat4List basis = identity_basis(2);
    basis[1] = affine(rot_x(-uniform(g, 2e-7, 8e-7)), Vec3::Zero());
    Target t;
    t.bone = 1;
    t.chain = 2;
    t.position = random_unit(g) * uniform(g, 40.0, 170.0);
    const Result r = pinvik::solve(s, basis, {t}, analytic());
    EXPECT_TRUE(r.converged) << "case " << i << ": misses by " << r.residuals[0];
    EXPECT_EQ(r.iterations, 1) << "case " << i;
  }
}

// A limb stretched out of reach (straight, above) and brought back bends again as it bends at rest, as
// Blender's IK (which starts from the rest pose on every frame) bends it: a knee that straightened must
// not come back bent backwards. (It came back bent about the lower bone's X axis, so backwards for
// half the limbs, or in whatever plane the rounding of the straight limb left.)
TEST(TwoBone, ALimbBroughtBackFromFullStretchBendsTheWayItDid) {
  Rng g(709);
  for (int i = 0; i < 20; ++i) {
    const Limb L = random_limb(g, i % 2 == 1);
    const double reach = reach_of(L);
    const Vec3 root = joints(L, L.basis).root, dir = random_unit(g), side = dir.unitOrthogonal();
    std::vector<Vec3> positions;
    const int frames = 40;
    for (int f = 0; f < frames; ++f) {  // 0.7 of the reach out to 1.5 and back, swaying sideways
      const double d = reach * (0.7 + 0.8 * std::sin(M_PI * f / (frames - 1)));
      positions.push_back(root + d * (dir + 0.2 * std::sin(0.3 * f) * side).normalized());
    }
    for (Method m : {Method::Analytic, Method::Dls}) {
      const std::string at = "case " + std::to_string(i) + " " + pinvik::method_name(m);
      const pinvik::SequenceResult s =
          pinvik::solve_sequence(L.skel, L.basis, {limb_target(L, positions[0])}, positions, {}, options_for(m));
      const long n = L.skel.bone_count();
      const Mat4List first(s.basis.begin(), s.basis.begin() + n), last(s.basis.end() - n, s.basis.end());
      EXPECT_TRUE(s.converged.front() && s.converged.back()) << at;
      EXPECT_FALSE(s.converged[frames / 2]) << at << ": the middle frames are out of reach";
      EXPECT_GT(bend_axis(L, last).dot(bend_axis(L, first)), 0.99) << at << ": the limb came back bent another way";
    }
  }
}

// The analytic answer and an iterative method agree on the effector: at the goal, or at the best
// reach. (lm: dls and pinv start from the closed form on these free limbs, see below. Out of reach, the
// iterations approach the straight limb only linearly, so they get 1000 there.)
TEST(TwoBone, MatchesIterativeEffector) {
  Rng g(704);
  for (int i = 0; i < 30; ++i) {
    const Limb L = random_limb(g, i % 2 == 0);
    const bool far = i % 3 == 0;
    const double reach = reach_of(L);
    const Vec3 goal = far ? Vec3(joints(L, L.basis).root + random_unit(g) * 2 * reach) : goal_at(g, L, 0.05, 0.95);
    const Result ra = pinvik::solve(L.skel, L.basis, {limb_target(L, goal)}, analytic());
    Options dls = options_for(Method::Lm);
    if (far) dls.max_iterations = 1000;
    const Result rd = pinvik::solve(L.skel, L.basis, {limb_target(L, goal)}, dls);
    EXPECT_EQ(ra.converged, rd.converged) << "case " << i;
    EXPECT_LE((joints(L, ra.basis).tip - joints(L, rd.basis).tip).norm(), far ? 1e-4 * reach : 2e-5) << "case " << i;
  }
}

// pinv and dls start from the closed form where it is exact and all they would do is pick a point on the
// circle of solutions: a free two-bone limb with one position goal gets analytic's answer bit for bit
// in one iteration. A stiffness, a limit or the rest objective makes the steps choose, as before.
TEST(TwoBone, DlsAndPinvStartFromTheClosedFormOnFreeLimbs) {
  Rng g(708);
  for (int i = 0; i < 20; ++i) {
    Limb L = random_limb(g, i % 2 == 0);
    const Target t = limb_target(L, goal_at(g, L, 0.05, 0.95));
    const Result ra = pinvik::solve(L.skel, L.basis, {t}, analytic());
    for (Method m : {Method::Dls, Method::Pinv}) {
      const Result r = pinvik::solve(L.skel, L.basis, {t}, options_for(m));
      EXPECT_TRUE(r.converged) << "case " << i;
      EXPECT_EQ(r.iterations, 1) << "case " << i;
      for (int b = 0; b < L.skel.bone_count(); ++b) EXPECT_EQ(r.basis[b], ra.basis[b]) << "case " << i;
    }
    for (int variant = 0; variant < 3; ++variant) {
      Limb V = L;
      Options o = options_for(Method::Dls);
      pinvik::JointSettings js;
      if (variant == 0) js.stiffness = {0.5, 0.0, 0.0};
      if (variant == 1) js.use_limit = {true, false, false}, js.min = {-3.0, 0, 0}, js.max = {3.0, 0, 0};
      if (variant == 2) o.rest_weight = 0.1;
      V.skel.set_ik(V.upper, js);
      const Result r = pinvik::solve(V.skel, V.basis, {t}, o);
      EXPECT_TRUE(r.converged) << "case " << i << " variant " << variant;
      EXPECT_GT(r.iterations, 1) << "case " << i << " variant " << variant;
      EXPECT_NE(r.basis[V.upper], ra.basis[V.upper]) << "case " << i << " variant " << variant;
    }
  }
}

// With use_pole the bend plane contains the pole, and the elbow lies on the pole's side of root->goal;
// pole_angle turns the plane about root->goal.
TEST(TwoBone, PoleSetsTheBendPlane) {
  Rng g(705);
  for (int i = 0; i < 40; ++i) {
    const Limb L = random_limb(g, i % 2 == 1);
    const Vec3 goal = goal_at(g, L, 0.1, 0.9);
    const Vec3 root = joints(L, L.basis).root;
    Target t = limb_target(L, goal);
    t.use_pole = true;
    t.pole = root + random_vec(g, 2.0);
    t.pole_angle = i % 4 == 3 ? uniform(g, -kPi, kPi) : 0.0;
    const Vec3 u = (goal - root).normalized();
    Vec3 pole_perp = (t.pole - root) - u * u.dot(t.pole - root);
    if (pole_perp.norm() < 0.1) continue;  // pole too close to the root->goal line
    pole_perp = axis_angle(u, t.pole_angle) * pole_perp.normalized();
    const Result r = pinvik::solve(L.skel, L.basis, {t}, analytic());
    EXPECT_TRUE(r.converged) << "case " << i;
    EXPECT_EQ(r.iterations, 1);
    const Joints j = joints(L, r.basis);
    EXPECT_LE((j.tip - goal).norm(), 1e-5);
    const Vec3 elbow = j.elbow - root;
    const Vec3 elbow_perp = elbow - u * u.dot(elbow);
    ASSERT_GT(elbow_perp.norm(), 1e-6);
    // In the plane through root, goal and the (turned) pole direction, on the pole's side.
    EXPECT_LE(std::abs(elbow.dot(u.cross(pole_perp))), 1e-9) << "case " << i;
    EXPECT_GT(elbow_perp.dot(pole_perp), 0) << "case " << i;
  }
}

// Locks on the elbow: the closed form cannot honour them alone; the refinement still reaches the goal.
TEST(TwoBone, LockedElbowIsRefined) {
  Rng g(706);
  int ok = 0;
  for (int i = 0; i < 20; ++i) {
    Limb L = random_limb(g, false);
    pinvik::JointSettings hinge;
    hinge.lock = {false, true, true};  // the elbow bends about its X axis only
    L.skel.set_ik(L.lower, hinge);
    // A goal the hinge can reach: FK of a random pose with an X-only elbow.
    Mat4List pose = random_pose(g, L.skel, 1.0, 1.0);
    const Vec3 goal = joints(L, pose).tip;
    const Result r = pinvik::solve(L.skel, L.basis, {limb_target(L, goal)}, analytic());
    ASSERT_TRUE(all_finite(r));
    const Vec3 a = basis_angles(r.basis[L.lower]);
    EXPECT_NEAR(a.y(), 0.0, 1e-9);
    EXPECT_NEAR(a.z(), 0.0, 1e-9);
    ok += r.converged;
  }
  EXPECT_GE(ok, 18);
}

TEST(TwoBone, LongerChainsAreRefused) {
  Rng g(707);
  const Skeleton s = random_chain(g, 3);
  Target t;
  t.bone = 2;
  t.position = Vec3(0.1, 0.2, 0.3);
  for (int chain : {3, 0, 1}) {
    t.chain = chain;
    expect_invalid([&] { pinvik::solve(s, identity_basis(3), {t}, analytic()); }, "targets[0]");
    expect_invalid([&] { pinvik::solve_sequence(s, identity_basis(3), {t}, {t.position}, {}, analytic()); },
                   "analytic");
  }
  // chain = 3 with use_tail = false moves the two bones above the effector: allowed.
  t.chain = 3;
  t.use_tail = false;
  const Result r = pinvik::solve(s, identity_basis(3), {t}, analytic());
  EXPECT_TRUE(all_finite(r));
}
