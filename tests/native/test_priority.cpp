// Priorities: targets of a higher priority are met first (a drag's pins), the lowest then gets as near
// as the null space of the others lets it, by task-priority steps that keep the others held.
#include "rigs.hpp"

using namespace rigs;
using pinvik::Options;
using pinvik::Result;

namespace {

// Humanoid tree (see rigs.hpp): hands 6 and 9, feet 12 and 15, every chain up to the hips.
Target to(int bone, const Vec3& position, int priority) {
  Target t;
  t.bone = bone;
  t.position = position;
  t.priority = priority;
  return t;
}

// Both feet and the right hand pinned where `pinned` has them; the left hand dragged to `goal`.
std::vector<Target> pins_and_drag(const Skeleton& s, const Mat4List& pinned, const Vec3& goal) {
  std::vector<Target> out{to(6, goal, 0)};
  for (int b : {9, 12, 15}) out.push_back(to(b, tail_of(pinned[b], s.length(b)), 1));
  return out;
}

}  // namespace

// Goals from one pose of the whole body: a solution exists, so the pins and the dragged hand all meet.
TEST(Priority, PinsHoldAndTheDraggedBoneReachesWhatTheyAllow) {
  const Tree tree = humanoid_tree();
  const Skeleton& s = tree.skel;
  Rng g(41);
  for (int i = 0; i < 8; ++i) {
    const Mat4List start = random_pose(g, s, 0.3, 0.2);
    const Mat4List goal_pose = reference_fk(s, random_pose(g, s, 0.3, 0.2));
    // Pins where the start has them, the hand where the goal pose has it: reachable when the goal
    // pose's hand is near the start's (small moves, as a drag makes them).
    const Mat4List pinned = reference_fk(s, start);
    const Vec3 hand = tail_of(pinned[6], s.length(6));
    const Vec3 goal = hand + 0.15 * (tail_of(goal_pose[6], s.length(6)) - hand);
    for (Method m : {Method::Pinv, Method::Dls, Method::Lm}) {
      Options o = options_for(m);
      o.restarts = 0;
      const Result r = pinvik::solve(s, start, pins_and_drag(s, pinned, goal), o);
      for (int t = 1; t < 4; ++t) EXPECT_LE(r.residuals[t], o.tolerance) << pinvik::method_name(m) << " case " << i;
      EXPECT_LE(r.residuals[0], o.tolerance) << pinvik::method_name(m) << " case " << i;
    }
  }
}

// Out of what the pins allow (the hand pulled 3 m away, well within the arm-and-spine chain's own
// reach of the free hand alone, not with the feet and the other hand held): the pins still hold, where
// one solve of all four trades them against the hand.
TEST(Priority, PinsHoldWhenTheDraggedBoneCannotReach) {
  const Tree tree = humanoid_tree();
  const Skeleton& s = tree.skel;
  Rng g(7);
  int traded = 0;
  for (int i = 0; i < 6; ++i) {
    const Mat4List start = random_pose(g, s, 0.3, 0.2);
    const Mat4List pinned = reference_fk(s, start);
    const Vec3 hand = tail_of(pinned[6], s.length(6));
    const Vec3 goal = hand + random_vec(g, 1.0).normalized() * 0.8;
    for (Method m : {Method::Pinv, Method::Dls, Method::Lm}) {
      Options o = options_for(m);
      o.restarts = 0;
      const std::vector<Target> ts = pins_and_drag(s, pinned, goal);
      const Result r = pinvik::solve(s, start, ts, o);
      for (int t = 1; t < 4; ++t) EXPECT_LE(r.residuals[t], o.tolerance) << pinvik::method_name(m) << " case " << i;
      EXPECT_LT(r.residuals[0], (goal - hand).norm()) << pinvik::method_name(m) << " case " << i;
      std::vector<Target> flat = ts;
      for (Target& t : flat) t.priority = 0;
      const Result joint = pinvik::solve(s, start, flat, o);
      traded += *std::max_element(joint.residuals.begin() + 1, joint.residuals.end()) > o.tolerance;
    }
  }
  EXPECT_GT(traded, 0);  // the cases need priorities: without them some pin gives way
}

// Only differences count: every target at priority 3 is the same solve as every target at 0.
TEST(Priority, OneLevelIsTheSolveWithoutPriorities) {
  const Tree tree = humanoid_tree();
  const Skeleton& s = tree.skel;
  Rng g(3);
  const Mat4List start = random_pose(g, s, 0.3, 0.2);
  const Mat4List goal_pose = reference_fk(s, random_pose(g, s, 0.5, 0.3));
  std::vector<Target> ts;
  for (int b : {6, 9, 12, 15}) ts.push_back(to(b, tail_of(goal_pose[b], s.length(b)), 0));
  const Result flat = pinvik::solve(s, start, ts, Options());
  for (Target& t : ts) t.priority = 3;
  const Result raised = pinvik::solve(s, start, ts, Options());
  EXPECT_EQ(flat.residuals, raised.residuals);
  for (int b = 0; b < s.bone_count(); ++b) EXPECT_TRUE(flat.basis[b] == raised.basis[b]) << "bone " << b;
}
