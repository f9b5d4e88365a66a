// Joint limits are never violated and locked axes keep their input value, for every method, on random
// chains with random limits, locks and stiffness, reachable and unreachable goals.
#include "rigs.hpp"

using namespace rigs;
using pinvik::JointSettings;
using pinvik::Options;
using pinvik::Result;

namespace {

struct LimitedCase {
  Skeleton skel;
  Mat4List basis;             // input: angles inside the limits, with location and scale
  std::vector<Vec3> angles;   // the input's swing-twist angles
  std::vector<Target> targets;
};

// Random limits on random axes (Blender's ranges: min in [-pi, 0], max in [0, pi]), some locked axes
// (never limited as well), random stiffness; input angles inside the limits.
LimitedCase limited_case(Rng& g, int n, bool two_bone) {
  Skeleton s = random_chain(g, n);
  LimitedCase c{s, {}, {}, {}};
  for (int b = 0; b < n; ++b) {
    JointSettings j;
    for (int a = 0; a < 3; ++a) {
      const double u = uniform(g, 0, 1);
      if (u < 0.5) {
        j.use_limit[a] = true;
        const double span = a == 1 ? kPi : 2.0;
        j.min[a] = -span * uniform(g, 0, 1);
        j.max[a] = span * uniform(g, 0, 1);
        if (uniform(g, 0, 1) < 0.1) j.max[a] = j.min[a] = 0.0;  // a zero range
      } else if (u < 0.65) {
        j.lock[a] = true;
      }
      if (uniform(g, 0, 1) < 0.3) j.stiffness[a] = uniform(g, 0, 0.9);
    }
    c.skel.set_ik(b, j);
    Vec3 a(uniform(g, -1, 1), uniform(g, -2.5, 2.5), uniform(g, -1, 1));
    for (int k = 0; k < 3; ++k)
      if (j.use_limit[k]) a[k] = uniform(g, j.min[k], j.max[k]);
    c.angles.push_back(a);
    c.basis.push_back(trs(random_vec(g, 0.2), joint_rotation(a), Vec3::Constant(uniform(g, 0.8, 1.2))));
  }
  double reach = 0;
  for (int b = 0; b < n; ++b) reach += s.length(b);
  const Mat4List pose = reference_fk(c.skel, c.basis);
  Target t;
  t.bone = n - 1;
  t.chain = two_bone ? 2 : 0;
  const double kind = uniform(g, 0, 1);
  if (kind < 0.4) {  // reachable: FK of another pose inside the limits
    const Mat4List goal_pose = reference_fk(c.skel, random_pose(g, c.skel, 1.0, 1.0));
    t.position = tail_of(goal_pose[n - 1], s.length(n - 1));
  } else {  // anywhere, often out of reach
    t.position = head_of(pose[0]) + random_vec(g, 1.5 * reach);
  }
  if (!two_bone && uniform(g, 0, 1) < 0.3) {
    t.use_rotation = true;
    t.rotation = random_rotation(g);
  }
  c.targets.push_back(t);
  if (!two_bone && n >= 4 && uniform(g, 0, 1) < 0.5) {
    Target mid;
    mid.bone = n / 2;
    mid.position = head_of(pose[0]) + random_vec(g, reach);
    c.targets.push_back(mid);
  }
  return c;
}

void check_limits(const LimitedCase& c, const Result& r, const std::string& label) {
  ASSERT_TRUE(all_finite(r)) << label;
  for (int b = 0; b < c.skel.bone_count(); ++b) {
    const JointSettings& j = c.skel.ik(b);
    bool moved = false;
    for (const Target& t : c.targets) moved = moved || chain_members(c.skel, t)[b];
    if (!moved) continue;
    const Vec3 a = basis_angles(r.basis[b]);
    for (int k = 0; k < 3; ++k) {
      if (j.use_limit[k]) {
        EXPECT_GE(a[k], j.min[k] - 1e-9) << label << " bone " << b << " axis " << k;
        EXPECT_LE(a[k], j.max[k] + 1e-9) << label << " bone " << b << " axis " << k;
      }
      if (j.lock[k]) {
        EXPECT_NEAR(a[k], c.angles[b][k], 1e-9) << label << " locked bone " << b << " axis " << k;
      }
    }
  }
}

}  // namespace

class Limits : public ::testing::TestWithParam<Method> {};

// (Locked axes fail here through the core bug that LockedSwingAxisKeepsItsValue isolates.)
TEST_P(Limits, NeverViolatedOnRandomChains) {
  Rng g(801);
  const Method m = GetParam();
  for (int i = 0; i < 40; ++i) {
    const LimitedCase c = limited_case(g, uniform_int(g, 3, 7), false);
    Options opt = options_for(m);
    if (i % 4 == 1) opt.rest_weight = 0.3;  // the null-space term must respect the limits too
    if (i % 4 == 2) opt.restarts = 2, opt.seed = i;
    check_limits(c, pinvik::solve(c.skel, c.basis, c.targets, opt),
                 std::string(pinvik::method_name(m)) + " case " + std::to_string(i));
  }
}

INSTANTIATE_TEST_SUITE_P(Methods, Limits, ::testing::Values(Method::Pinv, Method::Dls, Method::Lm),
                         [](const ::testing::TestParamInfo<Method>& i) { return std::string(pinvik::method_name(i.param)); });

// The analytic method on limited two-bone chains (the last two bones of 2-4 bone chains).
TEST(Limits, AnalyticTwoBoneNeverViolated) {
  Rng g(802);
  for (int i = 0; i < 60; ++i) {
    const LimitedCase c = limited_case(g, uniform_int(g, 2, 4), true);
    check_limits(c, pinvik::solve(c.skel, c.basis, c.targets, options_for(Method::Analytic)),
                 "analytic case " + std::to_string(i));
  }
}

// The swing limit of a hinge: a goal that needs more bend than the limit allows ends at the limit.
TEST(Limits, HingeStopsAtItsLimit) {
  const Skeleton base = straight_chain({1.0, 1.0});
  for (Method m : {Method::Pinv, Method::Dls, Method::Lm, Method::Analytic}) {
    Skeleton s = base;
    JointSettings root_fixed;
    root_fixed.lock = {true, true, true};
    s.set_ik(0, root_fixed);
    JointSettings elbow;
    elbow.lock = {true, true, false};  // bends about Z only
    elbow.use_limit[2] = true;
    elbow.min[2] = 0.0;
    elbow.max[2] = 0.5;
    s.set_ik(1, elbow);
    // Goal on the unit circle around the elbow at 90 degrees: the limit holds the bend at 0.5 rad.
    Target t;
    t.bone = 1;
    t.chain = 2;
    t.position = Vec3(-1, 1, 0);
    const Result r = pinvik::solve(s, identity_basis(2), {t}, options_for(m));
    ASSERT_TRUE(all_finite(r));
    EXPECT_NEAR(basis_angles(r.basis[1]).z(), 0.5, 1e-6) << pinvik::method_name(m);
    EXPECT_NEAR(basis_angles(r.basis[0]).norm(), 0.0, 1e-12);
    EXPECT_FALSE(r.converged);
  }
}

// Stiffness 0.99 on every axis of the root: it still moves (weight 0.01), limits still hold.
TEST(Limits, StiffJointsStillSolve) {
  Rng g(803);
  Skeleton s = random_chain(g, 4);
  JointSettings stiff;
  stiff.stiffness = Vec3::Constant(0.99);
  s.set_ik(0, stiff);
  const Mat4List goal_pose = reference_fk(s, random_pose(g, s, 0.6, 0.6));
  Target t;
  t.bone = 3;
  t.position = tail_of(goal_pose[3], s.length(3));
  for (Method m : {Method::Pinv, Method::Dls, Method::Lm}) {
    const Result r = pinvik::solve(s, identity_basis(4), {t}, options_for(m));
    EXPECT_TRUE(r.converged) << pinvik::method_name(m);
  }
}

// CORE BUG (reported): a locked swing axis (x) with the other swing axis (z) free and unlimited. The
// solver keeps theta_x, but lets z grow until |(x, z)| > pi; that rotation reads back as the opposite
// swing with another x, so the locked value is lost, and a sequence's next frame starts from it.
TEST(Limits, LockedSwingAxisKeepsItsValue) {
  Skeleton s = straight_chain({1.0, 1.0});
  JointSettings j;
  j.lock[0] = true;
  s.set_ik(1, j);
  Rng g(804);
  int lost = 0;
  for (int i = 0; i < 100; ++i) {
    const Vec3 a(uniform(g, -1, 1), uniform(g, -2.5, 2.5), uniform(g, -1, 1));
    Mat4List b = identity_basis(2);
    b[1] = affine(joint_rotation(a), Vec3::Zero());
    Target t;
    t.bone = 1;
    t.chain = 1;
    t.position = random_vec(g, 3);
    const pinvik::Result r = pinvik::solve(s, b, {t}, options_for(Method::Dls));
    lost += std::abs(basis_angles(r.basis[1]).x() - a.x()) > 1e-9;
  }
  EXPECT_EQ(lost, 0) << "locked x changed in " << lost << "/100 solves";

  // The sequence symptom: goals circling the elbow, the locked x must stay at its value every frame.
  Mat4List b = identity_basis(2);
  b[1] = affine(joint_rotation(Vec3(0.4, 0, 0)), Vec3::Zero());
  std::vector<Vec3> goals;
  for (int f = 0; f < 24; ++f) goals.push_back(Vec3(0, 1, 0) + 2.0 * Vec3(std::sin(0.5 * f), std::cos(0.5 * f), 0.3));
  Target t;
  t.bone = 1;
  t.chain = 1;
  const pinvik::SequenceResult seq = pinvik::solve_sequence(s, b, {t}, goals, {}, options_for(Method::Dls));
  for (int f = 0; f < seq.frames; ++f) EXPECT_NEAR(basis_angles(seq.basis[f * 2 + 1]).x(), 0.4, 1e-9) << "frame " << f;
}

// The fuzz sweep's case: a swing limit away from zero (x in [1.8, 2.3], z free) and goals all over the
// unit sphere, so many solves end with a swing near pi. Capping the swing at pi and then clamping x
// pushed it past pi again, and the rotation read back with x outside its limit (81 dls, 293 pinv, 265
// lm of 2000 goals). A locked x beside a limited z reads back unchanged too.
TEST(Limits, HoldNearAHalfTurnSwing) {
  Skeleton limited({-1}, Mat4List{Mat4::Identity()}, {1.0});
  JointSettings j;
  j.use_limit[0] = true;
  j.min[0] = 1.8;
  j.max[0] = 2.3;
  limited.set_ik(0, j);
  Skeleton locked({-1}, Mat4List{Mat4::Identity()}, {1.0});
  JointSettings k;
  k.lock[0] = true;
  k.use_limit[2] = true;
  k.min[2] = -3.0;
  k.max[2] = 3.0;
  locked.set_ik(0, k);
  const Mat4List locked_basis{affine(joint_rotation(Vec3(1.2, 0.0, 0.0)), Vec3::Zero())};
  for (Method m : {Method::Pinv, Method::Dls, Method::Lm}) {
    Rng g(805);
    int outside = 0, moved = 0;
    for (int i = 0; i < 2000; ++i) {
      Target t;
      t.bone = 0;
      t.position = random_unit(g);
      const Vec3 a = basis_angles(pinvik::solve(limited, identity_basis(1), {t}, options_for(m)).basis[0]);
      outside += a.x() < 1.8 - 1e-9 || a.x() > 2.3 + 1e-9;
      const Vec3 b = basis_angles(pinvik::solve(locked, locked_basis, {t}, options_for(m)).basis[0]);
      moved += std::abs(b.x() - 1.2) > 1e-9 || std::abs(b.z()) > 3.0 + 1e-9;
    }
    EXPECT_EQ(outside, 0) << pinvik::method_name(m) << ": x outside [1.8, 2.3]";
    EXPECT_EQ(moved, 0) << pinvik::method_name(m) << ": locked x or limited z changed";
  }
}
