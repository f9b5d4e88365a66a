// Independent groups: targets that cannot affect each other are solved apart, each bit-identical to
// solving it alone, so an unreachable or slow target never changes another group's result.
#include "rigs.hpp"

using namespace rigs;
using pinvik::Options;
using pinvik::Result;

namespace {

// Humanoid tree bones: 0 hips, 1 spine, 2 chest, 3 neck, arms 4-6 / 7-9 off the chest, legs 10-12 / 13-15.
// A random pose of the two-bone limb ends only (what chain-2 targets on bones 6, 9, 12, 15 can reach).
Mat4List limb_pose(Rng& g, const Tree& tree) {
  const Mat4List random = random_pose(g, tree.skel, 0.5, 0.5);
  Mat4List basis = identity_basis(tree.skel.bone_count());
  for (int b : {5, 6, 8, 9, 11, 12, 14, 15}) basis[b] = random[b];
  return basis;
}

Target at(int bone, int chain, const Vec3& position) {
  Target t;
  t.bone = bone;
  t.chain = chain;
  t.position = position;
  return t;
}

std::vector<Target> only(const std::vector<Target>& all, std::initializer_list<int> which) {
  std::vector<Target> out;
  for (int i : which) out.push_back(all[i]);
  return out;
}

}  // namespace

TEST(Groups, ChainsThatShareOrMoveEachOtherJoin) {
  const Tree tree = humanoid_tree();
  const Mat4List b = identity_basis(tree.skel.bone_count());
  const Options o;
  // Two forearms (chain 2) and a shin: three groups.
  EXPECT_EQ(pinvik::independent_groups(tree.skel, b, {at(6, 2, Vec3::Zero()), at(9, 2, Vec3::Zero()),
                                                      at(12, 2, Vec3::Zero())}, o),
            (std::vector<std::vector<int>>{{0}, {1}, {2}}));
  // A chain that holds the chest (the neck with chain 3: neck, chest, spine) moves both hands:
  // one group, and a shin stays apart.
  EXPECT_EQ(pinvik::independent_groups(tree.skel, b, {at(6, 2, Vec3::Zero()), at(3, 3, Vec3::Zero()),
                                                      at(12, 2, Vec3::Zero()), at(9, 3, Vec3::Zero())}, o),
            (std::vector<std::vector<int>>{{0, 1, 3}, {2}}));
  // Chains that share a bone: the hand (chain 3) and the forearm (chain 1) of one arm.
  EXPECT_EQ(pinvik::independent_groups(tree.skel, b, {at(6, 3, Vec3::Zero()), at(5, 1, Vec3::Zero())}, o),
            (std::vector<std::vector<int>>{{0, 1}}));
  // A chain bone that cannot move (every axis IK-locked) joins nothing.
  Skeleton locked = tree.skel;
  pinvik::JointSettings fixed;
  fixed.lock = {true, true, true};
  locked.set_ik(2, fixed);
  EXPECT_EQ(pinvik::independent_groups(locked, b, {at(6, 3, Vec3::Zero()), at(3, 2, Vec3::Zero())}, o),
            (std::vector<std::vector<int>>{{0}, {1}}));
}

// The robustness issue's case: one unreachable target beside reachable ones in other groups. Each
// group's bones, residuals, convergence and iterations are what solving it alone gives, bit for bit.
TEST(Groups, AnUnreachableTargetLeavesTheOtherGroupsAsTheyAreAlone) {
  const Tree tree = humanoid_tree();
  const int n = tree.skel.bone_count();
  Rng g(901);
  const Mat4List goal_pose = reference_fk(tree.skel, limb_pose(g, tree));
  const auto reach = [&](int bone) { return tail_of(goal_pose[bone], tree.skel.length(bone)); };
  const std::vector<Target> all{at(6, 2, reach(6)), at(9, 2, Vec3(40, 0, 0)), at(12, 2, reach(12)),
                                at(15, 2, reach(15))};
  for (Method m : {Method::Pinv, Method::Dls, Method::Lm, Method::Analytic}) {
    Options o = options_for(m);
    o.restarts = 3;
    const Result r = pinvik::solve(tree.skel, identity_basis(n), all, o);
    EXPECT_FALSE(r.converged);
    EXPECT_EQ(r.target_converged, (std::vector<char>{1, 0, 1, 1})) << pinvik::method_name(m);
    int iterations = 0;
    for (int i : {0, 1, 2, 3}) {
      const Result alone = pinvik::solve(tree.skel, identity_basis(n), only(all, {i}), o);
      EXPECT_EQ(r.residuals[i], alone.residuals[0]) << pinvik::method_name(m) << " target " << i;
      EXPECT_EQ(r.target_converged[i], alone.target_converged[0]);
      for (int b : {all[i].bone, tree.skel.parent(all[i].bone)}) EXPECT_EQ(r.basis[b], alone.basis[b]);
      iterations += alone.iterations;
    }
    EXPECT_EQ(r.iterations, iterations);
    EXPECT_LE(r.residuals[0], 1e-5);
    EXPECT_LE(r.residuals[2], 1e-5);
  }
}

// The same in a sequence: each group's frames are those of a sequence of that group alone.
TEST(Groups, SequencesSolveEachGroupAlone) {
  const Tree tree = humanoid_tree();
  const int n = tree.skel.bone_count();
  Rng g(902);
  std::vector<Vec3> both, left;
  for (int f = 0; f < 12; ++f) {
    const Mat4List pose = reference_fk(tree.skel, limb_pose(g, tree));
    left.push_back(tail_of(pose[6], tree.skel.length(6)));
    both.push_back(left.back());
    both.push_back(Vec3(0, 50.0 + f, 0));  // the right hand: out of reach on every frame
  }
  const std::vector<Target> targets{at(6, 2, Vec3::Zero()), at(9, 2, Vec3::Zero())};
  const auto s = pinvik::solve_sequence(tree.skel, identity_basis(n), targets, both, {}, Options{});
  const auto alone = pinvik::solve_sequence(tree.skel, identity_basis(n), only(targets, {0}), left, {}, Options{});
  for (int f = 0; f < 12; ++f) {
    EXPECT_EQ(s.residuals[2 * f], alone.residuals[f]) << "frame " << f;
    EXPECT_EQ(s.target_converged[2 * f], 1);
    EXPECT_EQ(s.target_converged[2 * f + 1], 0);
    for (int b : {5, 6}) EXPECT_EQ(s.basis[f * n + b], alone.basis[f * n + b]);
    for (int b : {0, 1, 2, 3, 4, 10, 11, 12, 13, 14, 15}) EXPECT_EQ(s.basis[f * n + b], Mat4::Identity());
  }
}

// Within a group, units that share no bone are solved upstream first, as Blender solves its IK trees
// parent first: the neck's chain (neck, chest, spine) moves the hands, so it is solved on its own and
// each forearm (chain 2) then on its result. An unreachable hand no longer holds the neck back (the
// animal rig's ear beside its eye), and each forearm's bones are what solving it alone on the neck's
// result gives.
TEST(Groups, UpstreamUnitsAreSolvedFirstAndUnspoiledByDownstreamOnes) {
  const Tree tree = humanoid_tree();
  const int n = tree.skel.bone_count();
  Rng g(903);
  const Mat4List pose = random_pose(g, tree.skel, 0.4, 0.3);
  const Vec3 neck_goal = tail_of(reference_fk(tree.skel, pose)[3], tree.skel.length(3));
  for (Method m : {Method::Pinv, Method::Dls, Method::Lm}) {
    const Options o = options_for(m);
    // The hand's goal: reachable by the forearm chain once the neck's chain has solved.
    Mat4List arm_pose = pinvik::solve(tree.skel, identity_basis(n), {at(3, 3, neck_goal)}, o).basis;
    for (int b : {5, 6}) arm_pose[b] = pose[b];
    const std::vector<Target> all{at(3, 3, neck_goal), at(6, 2, tail_of(reference_fk(tree.skel, arm_pose)[6], tree.skel.length(6))),
                                  at(9, 2, Vec3(0, 40, 0))};
    EXPECT_EQ(pinvik::independent_groups(tree.skel, identity_basis(n), all, o),
              (std::vector<std::vector<int>>{{0, 1, 2}}));
    const Result r = pinvik::solve(tree.skel, identity_basis(n), all, o);
    EXPECT_EQ(r.target_converged, (std::vector<char>{1, 1, 0})) << pinvik::method_name(m);
    const Result neck = pinvik::solve(tree.skel, identity_basis(n), only(all, {0}), o);
    EXPECT_EQ(r.residuals[0], neck.residuals[0]) << pinvik::method_name(m);
    for (int b : {1, 2, 3}) EXPECT_EQ(r.basis[b], neck.basis[b]);
    for (int i : {1, 2}) {
      const Result arm = pinvik::solve(tree.skel, neck.basis, only(all, {i}), o);
      EXPECT_EQ(r.residuals[i], arm.residuals[0]) << pinvik::method_name(m) << " target " << i;
      for (int b : {all[i].bone, tree.skel.parent(all[i].bone)}) EXPECT_EQ(r.basis[b], arm.basis[b]);
    }
    EXPECT_LE(r.residuals[1], 1e-5);
  }
}

// Priorities within a unit: both hands reach to the hips (chain 0, sharing spine and chest), one goal
// out of reach. The reachable hand still reaches, as it does when the other target is removed, and the
// unreachable one gets as near as it can without moving it off its goal.
TEST(Groups, AReachableTargetStillReachesBesideAnUnreachableOneOnSharedBones) {
  const Tree tree = humanoid_tree();
  const int n = tree.skel.bone_count();
  Rng g(904);
  const Mat4List goal_pose = reference_fk(tree.skel, random_pose(g, tree.skel, 0.4, 0.3));
  const std::vector<Target> all{at(6, 0, tail_of(goal_pose[6], tree.skel.length(6))), at(9, 0, Vec3(30, 0, 0))};
  for (Method m : {Method::Pinv, Method::Dls, Method::Lm}) {
    const Options o = options_for(m);
    const Result alone = pinvik::solve(tree.skel, identity_basis(n), only(all, {0}), o);
    ASSERT_TRUE(alone.converged) << pinvik::method_name(m);
    const Result r = pinvik::solve(tree.skel, identity_basis(n), all, o);
    EXPECT_EQ(r.target_converged, (std::vector<char>{1, 0})) << pinvik::method_name(m);
    EXPECT_LE(r.residuals[0], o.tolerance);
    // Nearer the far goal than the pose that only reached the first target.
    const Mat4List alone_pose = reference_fk(tree.skel, alone.basis);
    EXPECT_LT(r.residuals[1], (tail_of(alone_pose[9], tree.skel.length(9)) - all[1].position).norm());
  }
}

// An unreachable target on shared bones leaves the others where a solve without it leaves them, also
// the one that misses for its limits: that solve (its own priorities included) comes first, and only
// then does the far target descend in the null space of all the others, each held where it was.
TEST(Groups, AFarTargetLeavesTheOthersInItsGroupAsTheyAreWithoutIt) {
  const Tree tree = humanoid_tree();
  Skeleton skel = tree.skel;
  const int n = skel.bone_count();
  pinvik::JointSettings tight;  // the right arm's chain may turn 0.05 rad per axis: its goal stays out of it
  tight.use_limit = {true, true, true};
  tight.min = Vec3::Constant(-0.05);
  tight.max = Vec3::Constant(0.05);
  for (int b : {0, 1, 2, 7, 8, 9}) skel.set_ik(b, tight);
  Rng g(905);
  int cases = 0;
  for (int i = 0; i < 6; ++i) {
    const Mat4List goal_pose = reference_fk(tree.skel, random_pose(g, tree.skel, 0.4, 0.3));
    const std::vector<Target> all{at(6, 0, tail_of(goal_pose[6], skel.length(6))),
                                  at(9, 0, tail_of(goal_pose[9], skel.length(9))), at(12, 0, Vec3(30, 0, 0))};
    for (Method m : {Method::Pinv, Method::Dls, Method::Lm}) {
      const Options o = options_for(m);
      const Result without = pinvik::solve(skel, identity_basis(n), only(all, {0, 1}), o);
      if (without.target_converged[1]) continue;  // the limits happened to allow it
      ++cases;
      const Result with = pinvik::solve(skel, identity_basis(n), all, o);
      EXPECT_EQ(with.target_converged[0], without.target_converged[0]) << pinvik::method_name(m) << " case " << i;
      if (without.target_converged[0]) {
        EXPECT_LE(with.residuals[0], o.tolerance);
      }
      EXPECT_LE(with.residuals[1], without.residuals[1] * (1 + 1e-12)) << pinvik::method_name(m) << " case " << i;
      EXPECT_FALSE(with.target_converged[2]);
    }
  }
  EXPECT_GE(cases, 6);
}
