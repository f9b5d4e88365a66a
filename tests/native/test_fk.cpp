// Forward kinematics against matrices worked out by hand, and against Blender's formula written with
// explicit inverses on random trees.
#include "rigs.hpp"

using namespace rigs;
using pinvik::forward_kinematics;

namespace {

const double kHalfPi = kPi / 2;

void expect_vec_near(const Vec3& got, const Vec3& want, double tol, const char* what) {
  EXPECT_LE((got - want).norm(), tol) << what << ": got " << got.transpose() << ", want " << want.transpose();
}
void expect_mat_near(const Mat4& got, const Mat4& want, double tol, const char* what) {
  EXPECT_LE((got - want).cwiseAbs().maxCoeff(), tol) << what << ":\n" << got << "\nwant\n" << want;
}

}  // namespace

// Two bones of length 1 along Y; the root turned 90 degrees about Z, the child 90 degrees about X.
TEST(ForwardKinematics, TwoBoneChainQuarterTurns) {
  const Skeleton s = straight_chain({1.0, 1.0});
  const Mat4List basis{affine(rot_z(kHalfPi), Vec3::Zero()), affine(rot_x(kHalfPi), Vec3::Zero())};
  const Mat4List pose = forward_kinematics(s, basis);
  ASSERT_EQ(pose.size(), 2u);

  // Root: Y turns to -X, so its tail is at (-1, 0, 0).
  expect_vec_near(head_of(pose[0]), Vec3(0, 0, 0), 1e-15, "head 0");
  expect_vec_near(tail_of(pose[0], 1.0), Vec3(-1, 0, 0), 1e-15, "tail 0");
  // Child: Rz(90) * T(0,1,0) * Rx(90) = [[0,0,1],[1,0,0],[0,1,0]] with translation (-1,0,0).
  Mat4 want = Mat4::Identity();
  want.topLeftCorner<3, 3>() << 0, 0, 1, 1, 0, 0, 0, 1, 0;
  want.block<3, 1>(0, 3) = Vec3(-1, 0, 0);
  expect_mat_near(pose[1], want, 1e-15, "pose 1");
  expect_vec_near(tail_of(pose[1], 1.0), Vec3(-1, 0, 1), 1e-15, "tail 1");
}

// Three bones in the XY plane, each turned about Z: tails are the planar sums l_i (-sin c_i, cos c_i).
TEST(ForwardKinematics, PlanarThreeBoneChain) {
  const std::vector<double> len{1.0, 0.7, 0.4};
  const double a[3] = {0.3, -0.8, 1.1};
  const Skeleton s = straight_chain(len);
  Mat4List basis;
  for (double ai : a) basis.push_back(affine(rot_z(ai), Vec3::Zero()));
  const Mat4List pose = forward_kinematics(s, basis);
  double c = 0.0;
  Vec3 head = Vec3::Zero();
  for (int i = 0; i < 3; ++i) {
    c += a[i];
    const Vec3 tail = head + len[i] * Vec3(-std::sin(c), std::cos(c), 0);
    expect_vec_near(head_of(pose[i]), head, 1e-14, "head");
    expect_vec_near(tail_of(pose[i], len[i]), tail, 1e-14, "tail");
    Mat3 Rc;
    Rc << std::cos(c), -std::sin(c), 0, std::sin(c), std::cos(c), 0, 0, 0, 1;
    EXPECT_LE((pose[i].topLeftCorner<3, 3>() - Rc).cwiseAbs().maxCoeff(), 1e-14);
    head = tail;
  }
}

// Root rest T(1,2,3) Rx(90); child head off the root's tail (rest_child = rest_root T(0.2, 1, 0));
// root basis with location (0.1, 0.2, 0.3), Rz(90) and scale (2, 3, 0.5); child basis Rz(90).
TEST(ForwardKinematics, OffsetChildRestRootLocationAndScale) {
  Mat3 Rx90;
  Rx90 << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  Mat3 Rz90;
  Rz90 << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  const Mat4 rest0 = affine(Rx90, Vec3(1, 2, 3));
  const Mat4 rest1 = affine(Rx90, Vec3(1.2, 2, 4));  // = rest0 * T(0.2, 1, 0), by hand
  const Skeleton s({-1, 0}, Mat4List{rest0, rest1}, {1.0, 0.5});
  const Mat4List basis{trs(Vec3(0.1, 0.2, 0.3), Rz90, Vec3(2, 3, 0.5)), affine(Rz90, Vec3::Zero())};
  const Mat4List pose = forward_kinematics(s, basis);

  Mat4 want0 = Mat4::Identity();  // Rx90 * Rz90 * diag(2, 3, 0.5), head rest0 * (0.1, 0.2, 0.3)
  want0.topLeftCorner<3, 3>() << 0, -3, 0, 0, 0, -0.5, 2, 0, 0;
  want0.block<3, 1>(0, 3) = Vec3(1.1, 1.7, 3.2);
  expect_mat_near(pose[0], want0, 1e-14, "pose 0");
  expect_vec_near(tail_of(pose[0], 1.0), Vec3(-1.9, 1.7, 3.2), 1e-14, "tail 0");

  // Child head: the root's scaled, turned frame carries the (0.2, 1, 0) offset to (-2.9, 0.6, 0.3) in
  // the root's rest frame, i.e. (-1.9, 1.7, 3.6); its Y axis (length 0.5) ends up along -Z.
  expect_vec_near(head_of(pose[1]), Vec3(-1.9, 1.7, 3.6), 1e-14, "head 1");
  expect_vec_near(tail_of(pose[1], 0.5), Vec3(-1.9, 1.7, 2.6), 1e-14, "tail 1");
  // The rest pose itself: identity bases give the rest matrices.
  const Mat4List at_rest = forward_kinematics(s, identity_basis(2));
  expect_mat_near(at_rest[0], rest0, 1e-15, "rest 0");
  expect_mat_near(at_rest[1], rest1, 1e-14, "rest 1");
  EXPECT_LE((s.offset(1) - translation(Vec3(0.2, 1, 0))).cwiseAbs().maxCoeff(), 1e-14);
}

// A grandchild inherits the parent's location, rotation and scale.
TEST(ForwardKinematics, ThreeBoneChainWithLocationOnMiddleBone) {
  const Skeleton s = straight_chain({1.0, 2.0, 1.0});
  // Middle bone: moved by (0, 0, 1) in its rest frame and scaled 2x; the tip bone turned -90 about Z.
  const Mat4List basis{Mat4::Identity(), trs(Vec3(0, 0, 1), Mat3::Identity(), Vec3(2, 2, 2)),
                       affine(rot_z(-kHalfPi), Vec3::Zero())};
  const Mat4List pose = forward_kinematics(s, basis);
  expect_vec_near(head_of(pose[1]), Vec3(0, 1, 1), 1e-15, "head 1");
  expect_vec_near(tail_of(pose[1], 2.0), Vec3(0, 5, 1), 1e-15, "tail 1");  // length 2, scale 2
  expect_vec_near(head_of(pose[2]), Vec3(0, 5, 1), 1e-14, "head 2");       // offset (0,2,0) scaled 2x
  expect_vec_near(tail_of(pose[2], 1.0), Vec3(2, 5, 1), 1e-14, "tail 2");  // Y -> +X, scaled 2x
}

// Random trees with random bases (location, rotation, non-uniform and negative scale): the core's
// FK equals Blender's formula with explicit inverses.
TEST(ForwardKinematics, MatchesReferenceOnRandomTrees) {
  Rng g(101);
  for (int trial = 0; trial < 20; ++trial) {
    const int n = uniform_int(g, 1, 12);
    std::vector<int> parents;
    Mat4List rest;
    std::vector<double> lengths;
    for (int i = 0; i < n; ++i) {
      parents.push_back(i == 0 ? -1 : uniform_int(g, -1, i - 1));
      rest.push_back(affine(random_rotation(g), random_vec(g, 2.0)));
      lengths.push_back(uniform(g, 0.0, 2.0));
    }
    const Skeleton s(parents, rest, lengths);
    Mat4List basis;
    for (int i = 0; i < n; ++i) {
      Vec3 scale(uniform(g, 0.5, 2), uniform(g, 0.5, 2), uniform(g, 0.5, 2));
      if (i % 5 == 3) scale.x() = -scale.x();
      basis.push_back(trs(random_vec(g, 1.0), random_rotation(g), scale));
    }
    const Mat4List got = forward_kinematics(s, basis);
    const Mat4List want = reference_fk(s, basis);
    for (int i = 0; i < n; ++i) expect_mat_near(got[i], want[i], 1e-10 * (1 + want[i].norm()), "random tree");
  }
}

// The Problem's internal FK (through replace_rotation of the swing-twist angles) agrees with FK.
TEST(ForwardKinematics, ProblemPoseMatchesForwardKinematics) {
  Rng g(102);
  const Tree tree = humanoid_tree();
  const Skeleton& s = tree.skel;
  Mat4List basis = random_pose(g, s, 1.0, 1.0);
  for (int b = 0; b < s.bone_count(); ++b)
    basis[b] = trs(random_vec(g, 0.1), basis[b].topLeftCorner<3, 3>(), Vec3::Constant(uniform(g, 0.8, 1.2)));
  std::vector<Target> targets;
  for (int e : tree.effectors) {
    Target t;
    t.bone = e;
    targets.push_back(t);
  }
  pinvik::Problem P(s, basis, targets, pinvik::Options{});
  P.evaluate(P.initial_theta());
  const Mat4List want = reference_fk(s, basis);
  for (size_t t = 0; t < targets.size(); ++t) {
    for (int b = targets[t].bone; b >= 0; b = s.parent(b))
      expect_mat_near(P.pose()[b], want[b], 1e-12, "problem pose");
    expect_vec_near(P.effector(static_cast<int>(t)), tail_of(want[targets[t].bone], s.length(targets[t].bone)),
                    1e-12, "effector");
  }
}

// A bone that turns one way while its parent turns the other has not turned in the space its chain
// hangs from; the parent has, by the whole angle, as it has in the armature's space.
TEST(AnchoredTurns, CountTheTurnInTheAnchorsSpace) {
  const Skeleton s = straight_chain({1.0, 1.0, 1.0});
  Mat4List basis = identity_basis(3);
  basis.push_back(Mat4::Identity());
  basis.push_back(affine(rot_x(0.3), Vec3::Zero()));
  basis.push_back(affine(rot_x(-0.3), Vec3::Zero()));
  const std::vector<double> t = pinvik::anchored_turns(s, basis, 2, {1, 2, 2}, {0, 0, 1});
  ASSERT_EQ(t.size(), 3u);
  EXPECT_NEAR(t[0], 0.3, 1e-14);  // bone 1 in bone 0's space
  EXPECT_NEAR(t[1], 0.0, 1e-14);  // bone 2 in bone 0's space: the turns cancel
  EXPECT_NEAR(t[2], 0.3, 1e-14);  // bone 2 in its parent's space: its own basis turn
  EXPECT_THROW(pinvik::anchored_turns(s, basis, 2, {3}, {0}), std::invalid_argument);
  EXPECT_THROW(pinvik::anchored_turns(s, basis, 3, {1}, {0}), std::invalid_argument);
}

// A bone that does not inherit rotation keeps its armature-space turn however its parent turns: in
// the parent's space it then turns the other way. And poses that overflow down a chain are refused.
TEST(AnchoredTurns, FollowTheBonesInheritanceAndRefuseOverflow) {
  Skeleton s = straight_chain({1.0, 1.0, 1.0});
  pinvik::Inheritance free_turning;
  free_turning.rotation = false;
  s.set_inheritance(2, free_turning);
  Mat4List basis = identity_basis(3);
  basis.push_back(Mat4::Identity());
  basis.push_back(affine(rot_x(0.4), Vec3::Zero()));  // the parent turns, bone 2 keeps its basis
  basis.push_back(Mat4::Identity());
  const std::vector<double> t = pinvik::anchored_turns(s, basis, 2, {2, 2}, {-1, 1});
  EXPECT_NEAR(t[0], 0.0, 1e-14);  // in the armature's space: still
  EXPECT_NEAR(t[1], 0.4, 1e-14);  // in its parent's space: the parent's turn, the other way

  const Skeleton deep = straight_chain(std::vector<double>(40, 1.0));
  Mat4List big(80, affine(1e12 * Mat3::Identity(), Vec3::Zero()));
  try {
    pinvik::anchored_turns(deep, big, 2, {39}, {-1});
    ADD_FAILURE() << "a pose beyond 1e15 was not refused";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("beyond 1e15"), std::string::npos) << e.what();
  }
}

