// Bad input is refused at the boundary with std::invalid_argument naming the argument.
#include <limits>

#include "rigs.hpp"

using namespace rigs;
using pinvik::JointSettings;
using pinvik::Options;

namespace {

const double kNaN = std::numeric_limits<double>::quiet_NaN();
const double kInf = std::numeric_limits<double>::infinity();

Skeleton three() { return straight_chain({1.0, 1.0, 1.0}); }
Mat4List rest3() {
  return Mat4List{Mat4::Identity(), translation(Vec3(0, 1, 0)), translation(Vec3(0, 2, 0))};
}
Target tip() {
  Target t;
  t.bone = 2;
  t.position = Vec3(1, 1, 0);
  return t;
}

}  // namespace

TEST(Validation, SkeletonParents) {
  expect_invalid([] { Skeleton({-1, 2, 1}, rest3(), {1, 1, 1}); }, "parents[1]");
  expect_invalid([] { Skeleton({-1, 1, 1}, rest3(), {1, 1, 1}); }, "parents[1]");  // its own parent
  expect_invalid([] { Skeleton({-1, 0, -2}, rest3(), {1, 1, 1}); }, "parents[2]");
  expect_invalid([] { Skeleton({0, 0, 1}, rest3(), {1, 1, 1}); }, "parents[0]");
}

TEST(Validation, SkeletonRestAndLengths) {
  expect_invalid([] { Skeleton({-1, 0, 1}, Mat4List{Mat4::Identity(), Mat4::Identity()}, {1, 1, 1}); }, "rest");
  expect_invalid([] { Skeleton({-1, 0, 1}, rest3(), {1, 1}); }, "lengths");
  expect_invalid([] { Skeleton({-1, 0, 1}, rest3(), {1, -0.5, 1}); }, "lengths[1]");
  expect_invalid([] { Skeleton({-1, 0, 1}, rest3(), {1, 1, kNaN}); }, "lengths[2]");
  Mat4List r = rest3();
  r[0](1, 2) = kNaN;
  expect_invalid([&] { Skeleton({-1, 0, 1}, r, {1, 1, 1}); }, "rest[0]");
  r = rest3();
  r[1](3, 0) = 0.5;  // not affine
  expect_invalid([&] { Skeleton({-1, 0, 1}, r, {1, 1, 1}); }, "rest[1]");
  r = rest3();
  r[2].topLeftCorner<3, 3>().setZero();  // singular
  expect_invalid([&] { Skeleton({-1, 0, 1}, r, {1, 1, 1}); }, "rest[2]");
  // An empty skeleton and zero lengths are fine.
  EXPECT_NO_THROW(Skeleton({}, Mat4List{}, {}));
  EXPECT_NO_THROW(Skeleton({-1}, Mat4List{Mat4::Identity()}, {0.0}));
}

TEST(Validation, SetIk) {
  Skeleton s = three();
  JointSettings j;
  j.use_limit[0] = true;
  j.min[0] = 0.5;
  j.max[0] = 0.2;
  expect_invalid([&] { s.set_ik(1, j); }, "min x");
  j = JointSettings{};
  j.min[1] = 0.1;
  j.max[1] = -0.1;
  expect_invalid([&] { s.set_ik(1, j); }, "min y");
  j = JointSettings{};
  j.min[2] = 0.3;
  expect_invalid([&] { s.set_ik(0, j); }, "min z");
  j = JointSettings{};
  j.stiffness[0] = 1.0;
  expect_invalid([&] { s.set_ik(2, j); }, "stiffness");
  j.stiffness[0] = -0.1;
  expect_invalid([&] { s.set_ik(2, j); }, "stiffness");
  j = JointSettings{};
  j.stretch = 1.5;
  expect_invalid([&] { s.set_ik(2, j); }, "stretch");
  j = JointSettings{};
  j.max[0] = kNaN;
  expect_invalid([&] { s.set_ik(2, j); }, "x");
  j = JointSettings{};
  j.min[2] = -4.0;
  expect_invalid([&] { s.set_ik(2, j); }, "z");
  expect_invalid([&] { s.set_ik(3, JointSettings{}); }, "bone");
  expect_invalid([&] { s.set_ik(-1, JointSettings{}); }, "bone");
  // The message names the bone.
  j = JointSettings{};
  j.stiffness[1] = 2.0;
  expect_invalid([&] { s.set_ik(2, j); }, "bone 2");
  // A failed set_ik leaves the old settings.
  EXPECT_DOUBLE_EQ(s.ik(2).stiffness[1], 0.0);
}

// Swing limits whose box holds no swing below pi (both axes away from zero): no rotation they allow
// reads back inside them, so they are refused (Blender's own limits always include zero).
TEST(Validation, SwingLimitsWithNoSwingBelowPi) {
  Skeleton s = three();
  JointSettings j;
  j.use_limit = {true, false, true};
  j.min = Vec3(2.4, 0, 2.2);
  j.max = Vec3(3.0, 0, 2.5);
  expect_invalid([&] { s.set_ik(1, j); }, "bone 1: the x and z limits allow no swing below pi");
  j.min = Vec3(1.8, 0, 1.0);  // hypot(1.8, 1.0) < pi: allowed
  EXPECT_NO_THROW(s.set_ik(1, j));
  // A locked x of 2.4 beside z limits [2.2, 2.5]: known only with the basis, refused by the solve.
  JointSettings k;
  k.lock[0] = true;
  k.use_limit[2] = true;
  k.min[2] = 2.2;
  k.max[2] = 2.5;
  s.set_ik(1, k);
  Mat4List b = identity_basis(3);
  b[1] = affine(joint_rotation(Vec3(2.4, 0, 0)), Vec3::Zero());
  expect_invalid([&] { pinvik::solve(s, b, {tip()}, Options{}); }, "basis[1]: its locked x angle and the z limits");
  b[1] = affine(joint_rotation(Vec3(0.5, 0, 0)), Vec3::Zero());
  EXPECT_NO_THROW(pinvik::solve(s, b, {tip()}, Options{}));
}

TEST(Validation, BasisAndForwardKinematics) {
  const Skeleton s = three();
  Mat4List b = identity_basis(3);
  b[1](0, 0) = kNaN;
  expect_invalid([&] { pinvik::solve(s, b, {tip()}, Options{}); }, "basis[1]");
  expect_invalid([&] { pinvik::forward_kinematics(s, b); }, "basis[1]");
  expect_invalid([&] { pinvik::solve(s, identity_basis(2), {tip()}, Options{}); }, "basis");
  expect_invalid([&] { pinvik::forward_kinematics(s, identity_basis(4)); }, "basis");
  b = identity_basis(3);
  b[2](3, 3) = 2.0;
  expect_invalid([&] { pinvik::solve(s, b, {tip()}, Options{}); }, "basis[2]");
  expect_invalid([&] { pinvik::solve_sequence(s, b, {tip()}, {Vec3::Zero()}, {}, Options{}); }, "basis0[2]");
}

TEST(Validation, Targets) {
  const Skeleton s = three();
  const Mat4List b = identity_basis(3);
  expect_invalid([&] { pinvik::solve(s, b, {}, Options{}); }, "targets");
  Target t = tip();
  t.bone = 3;
  expect_invalid([&] { pinvik::solve(s, b, {t}, Options{}); }, "targets[0].bone");
  t.bone = -1;
  expect_invalid([&] { pinvik::solve(s, b, {tip(), t}, Options{}); }, "targets[1].bone");
  t = tip();
  t.position.y() = kNaN;
  expect_invalid([&] { pinvik::solve(s, b, {t}, Options{}); }, "targets[0].position");
  t.position.y() = kInf;
  expect_invalid([&] { pinvik::solve(s, b, {t}, Options{}); }, "targets[0].position");
  t = tip();
  t.weight = -1;
  expect_invalid([&] { pinvik::solve(s, b, {t}, Options{}); }, "targets[0].weight");
  t = tip();
  t.rotation_weight = kNaN;
  expect_invalid([&] { pinvik::solve(s, b, {t}, Options{}); }, "targets[0].rotation_weight");
  t = tip();
  t.chain = -1;
  expect_invalid([&] { pinvik::solve(s, b, {t}, Options{}); }, "targets[0].chain");
  t = tip();
  t.use_rotation = true;
  t.rotation(0, 0) = kNaN;
  expect_invalid([&] { pinvik::solve(s, b, {t}, Options{}); }, "targets[0].rotation");
  t.rotation = 2.0 * Mat3::Identity();  // not a rotation
  expect_invalid([&] { pinvik::solve(s, b, {t}, Options{}); }, "targets[0].rotation");
  t.rotation = -Mat3::Identity();  // a reflection
  expect_invalid([&] { pinvik::solve(s, b, {t}, Options{}); }, "targets[0].rotation");
  t = tip();
  t.pole.x() = kNaN;
  expect_invalid([&] { pinvik::solve(s, b, {t}, Options{}); }, "targets[0].pole");
  // A rotation matrix that is not used (use_rotation false) is not checked.
  t = tip();
  t.rotation = 2.0 * Mat3::Identity();
  EXPECT_NO_THROW(pinvik::solve(s, b, {t}, Options{}));
}

TEST(Validation, Options) {
  const Skeleton s = three();
  const Mat4List b = identity_basis(3);
  const auto bad = [&](auto&& set, const std::string& needle) {
    Options o;
    set(o);
    expect_invalid([&] { pinvik::solve(s, b, {tip()}, o); }, needle);
  };
  bad([](Options& o) { o.max_iterations = -1; }, "options.max_iterations");
  bad([](Options& o) { o.tolerance = 0; }, "options.tolerance");
  bad([](Options& o) { o.tolerance = kNaN; }, "options.tolerance");
  bad([](Options& o) { o.rotation_tolerance = -1; }, "options.rotation_tolerance");
  bad([](Options& o) { o.damping = -1; }, "options.damping");
  bad([](Options& o) { o.step = 0; }, "options.step");
  bad([](Options& o) { o.step = 1.5; }, "options.step");
  bad([](Options& o) { o.max_halvings = -1; }, "options.max_halvings");
  bad([](Options& o) { o.max_step = 0; }, "options.max_step");
  bad([](Options& o) { o.rest_weight = -1; }, "options.rest_weight");
  bad([](Options& o) { o.restarts = -1; }, "options.restarts");
  bad([](Options& o) { o.preferred = identity_basis(2); }, "options.preferred");
  bad([](Options& o) { o.preferred = identity_basis(3), o.preferred[1](2, 2) = kNaN; }, "options.preferred[1]");
  bad([](Options& o) { o.beta = {1, 1, 1}; }, "options.beta");
  bad([](Options& o) { o.beta = std::vector<double>(9, 1.0), o.beta[4] = -1; }, "options.beta[4]");
  expect_invalid([] { pinvik::parse_method("newton"); }, "method");
  EXPECT_EQ(pinvik::parse_method("lm"), Method::Lm);
  for (Method m : {Method::Pinv, Method::Dls, Method::Analytic, Method::Lm})
    EXPECT_EQ(pinvik::parse_method(pinvik::method_name(m)), m);
  bad([](Options& o) { o.iteration_budget = 0; }, "options.iteration_budget");
  bad([](Options& o) { o.restart_budget = -1; }, "options.restart_budget");
  bad([](Options& o) { o.restart_budget = std::nan(""); }, "options.restart_budget");
}

TEST(Validation, SolveSequence) {
  const Skeleton s = three();
  const Mat4List b = identity_basis(3);
  Target t2 = tip();
  t2.bone = 1;
  const std::vector<Target> two{tip(), t2};
  expect_invalid([&] { pinvik::solve_sequence(s, b, two, std::vector<Vec3>(3, Vec3::Zero()), {}, Options{}); },
                 "positions");
  std::vector<Vec3> pos(4, Vec3::Zero());
  pos[3].z() = kNaN;
  expect_invalid([&] { pinvik::solve_sequence(s, b, two, pos, {}, Options{}); }, "positions[1, 1]");
  pos[3].z() = 0;
  expect_invalid([&] { pinvik::solve_sequence(s, b, two, pos, std::vector<Mat3>(3, Mat3::Identity()), Options{}); },
                 "rotations");
  std::vector<Target> rot = two;
  rot[0].use_rotation = true;
  std::vector<Mat3> R(4, Mat3::Identity());
  R[2] = 3.0 * Mat3::Identity();
  expect_invalid([&] { pinvik::solve_sequence(s, b, rot, pos, R, Options{}); }, "rotations[1, 0]");
  R[2] = Mat3::Identity();
  R[2](1, 1) = kNaN;
  expect_invalid([&] { pinvik::solve_sequence(s, b, rot, pos, R, Options{}); }, "rotations[1, 0]");
  // Rotations of targets without use_rotation are ignored.
  R[2] = Mat3::Identity();
  R[3] = 5.0 * Mat3::Identity();
  EXPECT_NO_THROW(pinvik::solve_sequence(s, b, rot, pos, R, Options{}));
  expect_invalid([&] { pinvik::solve_sequence(s, b, {}, pos, {}, Options{}); }, "targets");
}

// Finite input that would overflow is refused, naming it (the fuzz sweep: a goal at 1e300 gave
// residuals of inf, a basis scaled by 1e200 a NaN in the result).
TEST(Validation, MagnitudesThatWouldOverflow) {
  const Skeleton s = three();
  Target far = tip();
  far.position = Vec3(1e300, 0, 0);
  expect_invalid([&] { pinvik::solve(s, identity_basis(3), {far}, Options{}); }, "targets[0].position holds a number beyond 1e12");
  expect_invalid([&] { pinvik::solve_sequence(s, identity_basis(3), {tip()}, {Vec3(0, 0, 2e12)}, {}, Options{}); },
                 "positions[0, 0] holds a number beyond 1e12");
  Mat4List huge = identity_basis(3);
  huge[0].topLeftCorner<3, 3>() *= 1e200;
  expect_invalid([&] { pinvik::solve(s, huge, {tip()}, Options{}); }, "basis[0] holds a number beyond 1e12");
  expect_invalid([&] { Skeleton({-1}, Mat4List{Mat4::Identity()}, {1e13}); }, "lengths[0]");
  // Scales within bounds that multiply down a chain past 1e15: the pose is refused, not overflowed.
  const Skeleton long_chain = straight_chain(std::vector<double>(6, 1.0));
  Mat4List scaled = identity_basis(6);
  for (Mat4& m : scaled) m.topLeftCorner<3, 3>() *= 1e4;
  Target t;
  t.bone = 5;
  expect_invalid([&] { pinvik::solve(long_chain, scaled, {t}, Options{}); }, "basis gives a pose beyond 1e15");
  expect_invalid([&] { pinvik::solve_sequence(long_chain, scaled, {t}, {Vec3::Zero()}, {}, Options{}); },
                 "basis0 gives a pose beyond 1e15");
  expect_invalid([&] { pinvik::solve_sequence(long_chain, identity_basis(6), {t}, {Vec3::Zero()}, {}, Options{}, scaled); },
                 "poses[0] gives a pose beyond 1e15");
  // Up to the bounds, results stay finite.
  Target edge = tip();
  edge.position = Vec3(1e12, -1e12, 1e12);
  const pinvik::Result r = pinvik::solve(s, identity_basis(3), {edge}, Options{});
  EXPECT_TRUE(all_finite(r));
  for (double v : r.residuals) EXPECT_TRUE(std::isfinite(v));
}
