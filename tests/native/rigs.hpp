// Shared helpers of the pinvik GoogleTest suite: test skeletons (rigs), random poses, and small
// independent re-implementations (Rodrigues rotations, Blender FK with explicit inverses, effector
// points) that the tests use as oracles instead of the core's own code paths.
#pragma once
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/SVD>

#include "pinvik/fk.hpp"
#include "pinvik/turns.hpp"
#include "pinvik/linear.hpp"
#include "pinvik/problem.hpp"
#include "pinvik/rotation.hpp"
#include "pinvik/skeleton.hpp"
#include "pinvik/solver.hpp"
#include "pinvik/target.hpp"

namespace rigs {

using pinvik::Mat3;
using pinvik::Mat4;
using pinvik::Mat4List;
using pinvik::MatX;
using pinvik::Method;
using pinvik::Quat;
using pinvik::Skeleton;
using pinvik::Target;
using pinvik::Vec3;
using pinvik::VecX;

constexpr double kPi = 3.14159265358979323846;
using Rng = std::mt19937;

// ---- random numbers -----------------------------------------------------------------------------
inline double uniform(Rng& g, double a, double b) { return std::uniform_real_distribution<double>(a, b)(g); }
inline int uniform_int(Rng& g, int a, int b) { return std::uniform_int_distribution<int>(a, b)(g); }
inline Vec3 random_unit(Rng& g) {
  std::normal_distribution<double> n(0.0, 1.0);
  Vec3 v;
  do v = Vec3(n(g), n(g), n(g));
  while (v.norm() < 1e-6);
  return v.normalized();
}
inline Vec3 random_vec(Rng& g, double r) { return Vec3(uniform(g, -r, r), uniform(g, -r, r), uniform(g, -r, r)); }
inline Quat random_quat(Rng& g) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Vector4d v;
  do v = Eigen::Vector4d(n(g), n(g), n(g), n(g));
  while (v.norm() < 1e-6);
  v.normalize();
  return Quat(v[0], v[1], v[2], v[3]);
}
inline VecX random_vecx(Rng& g, int n) {
  VecX v(n);
  for (int i = 0; i < n; ++i) v[i] = uniform(g, -1, 1);
  return v;
}
inline MatX random_matx(Rng& g, int r, int c) {
  MatX m(r, c);
  for (int i = 0; i < r; ++i)
    for (int j = 0; j < c; ++j) m(i, j) = uniform(g, -1, 1);
  return m;
}

// ---- rotations and matrices, written out independently of the core --------------------------------
inline Mat3 hat(const Vec3& w) {
  Mat3 W;
  W << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
  return W;
}
// Rodrigues: I + sin(a) K + (1 - cos(a)) K^2 for a unit axis.
inline Mat3 axis_angle(const Vec3& axis, double angle) {
  const Mat3 K = hat(axis.normalized());
  return Mat3::Identity() + std::sin(angle) * K + (1.0 - std::cos(angle)) * K * K;
}
inline Mat3 rot_x(double a) {
  Mat3 R;
  R << 1, 0, 0, 0, std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a);
  return R;
}
inline Mat3 rot_y(double a) {
  Mat3 R;
  R << std::cos(a), 0, std::sin(a), 0, 1, 0, -std::sin(a), 0, std::cos(a);
  return R;
}
inline Mat3 rot_z(double a) {
  Mat3 R;
  R << std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a), 0, 0, 0, 1;
  return R;
}
inline Mat3 random_rotation(Rng& g) { return random_quat(g).toRotationMatrix(); }
// The joint convention of rotation.hpp, R = exp([x, 0, z]) * rotY(y), from Rodrigues.
inline Mat3 joint_rotation(const Vec3& a) {
  const Vec3 s(a.x(), 0.0, a.z());
  const double t = s.norm();
  const Mat3 S = t > 0 ? axis_angle(s / t, t) : Mat3::Identity();
  return S * rot_y(a.y());
}
// Nearest rotation (polar factor) of a 3x3 matrix, by SVD.
inline Mat3 polar_rotation(const Mat3& A) {
  Eigen::JacobiSVD<Mat3> svd(A, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 R = svd.matrixU() * svd.matrixV().transpose();
  if (R.determinant() < 0) R = -R;  // negative scale: Blender negates all three sizes
  return R;
}
// Rotation angle between two rotation matrices.
inline double angle_between(const Mat3& A, const Mat3& B) {
  const double c = std::clamp(((A.transpose() * B).trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c);
}
inline Mat4 affine(const Mat3& L, const Vec3& t) {
  Mat4 M = Mat4::Identity();
  M.topLeftCorner<3, 3>() = L;
  M.block<3, 1>(0, 3) = t;
  return M;
}
inline Mat4 translation(const Vec3& t) { return affine(Mat3::Identity(), t); }
// Blender's matrix_basis = Translation(loc) * Rotation * Scale(scale).
inline Mat4 trs(const Vec3& loc, const Mat3& R, const Vec3& scale) { return affine(R * scale.asDiagonal(), loc); }
inline Mat4List identity_basis(int n) { return Mat4List(n, Mat4::Identity()); }

inline Vec3 head_of(const Mat4& pose) { return pose.block<3, 1>(0, 3); }
inline Vec3 tail_of(const Mat4& pose, double length) {
  return (pose * Eigen::Vector4d(0, length, 0, 1)).head<3>();
}

// Blender's FK written with explicit inverses: root pose = rest @ basis,
// child pose = pose_parent @ inv(rest_parent) @ rest @ basis. Bones that inherit otherwise go through
// Skeleton::compose (checked against Blender itself in tests/blender).
inline Mat4List reference_fk(const Skeleton& s, const Mat4List& basis) {
  Mat4List pose(s.bone_count());
  for (int i = 0; i < s.bone_count(); ++i) {
    const int p = s.parent(i);
    if (!s.inheritance(i).full()) pose[i] = s.compose(i, p < 0 ? nullptr : &pose[p], basis[i]);
    else pose[i] = p < 0 ? Mat4(s.rest(i) * basis[i]) : Mat4(pose[p] * s.rest(p).inverse() * s.rest(i) * basis[i]);
  }
  return pose;
}
inline Vec3 effector_point(const Skeleton& s, const Mat4List& pose, const Target& t) {
  return t.use_tail ? tail_of(pose[t.bone], s.length(t.bone)) : head_of(pose[t.bone]);
}
inline Vec3 effector_point(const Skeleton& s, const Mat4List& basis_or_pose, const Target& t, bool is_basis) {
  return is_basis ? effector_point(s, reference_fk(s, basis_or_pose), t) : effector_point(s, basis_or_pose, t);
}
// Bones that move target t's effector point, from the target's definition (not the core's chain()).
inline std::vector<char> chain_members(const Skeleton& s, const Target& t) {
  std::vector<char> m(s.bone_count(), 0);
  int b = t.bone, count = 0;
  while (b >= 0 && (t.chain == 0 || count < t.chain)) {
    if (t.use_tail || b != t.bone) m[b] = 1;
    b = s.parent(b);
    ++count;
  }
  return m;
}

// Swing-twist angles of a basis' rotation, through the public split.
inline Vec3 basis_angles(const Mat4& basis) {
  return pinvik::swing_twist_angles(pinvik::split_basis(basis).rotation);
}
inline bool same_bits(const Mat4& a, const Mat4& b) { return std::memcmp(a.data(), b.data(), sizeof(double) * 16) == 0; }
inline bool same_bits(const Mat4List& a, const Mat4List& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (!same_bits(a[i], b[i])) return false;
  return true;
}
inline bool all_finite(const pinvik::Result& r) {
  for (const Mat4& m : r.basis)
    if (!m.allFinite()) return false;
  for (double v : r.residuals)
    if (!std::isfinite(v)) return false;
  for (double v : r.rotation_residuals)
    if (!std::isfinite(v)) return false;
  return true;
}

// ---- skeletons ----------------------------------------------------------------------------------
// Rest matrix of a bone from head, tail and a hint for its Z axis, as an edit bone defines it.
inline Mat4 rest_from_head_tail(const Vec3& head, const Vec3& tail, const Vec3& z_hint) {
  const Vec3 y = (tail - head).normalized();
  Vec3 x = y.cross(z_hint);
  if (x.norm() < 1e-6) x = y.unitOrthogonal();
  x.normalize();
  Mat3 R;
  R.col(0) = x;
  R.col(1) = y;
  R.col(2) = x.cross(y);
  return affine(R, head);
}
struct BoneSpec {
  int parent;
  Vec3 head, tail;
};
inline Skeleton skeleton_from(const std::vector<BoneSpec>& bones, const Vec3& z_hint = Vec3::UnitY()) {
  std::vector<int> parents;
  Mat4List rest;
  std::vector<double> lengths;
  for (const BoneSpec& b : bones) {
    parents.push_back(b.parent);
    rest.push_back(rest_from_head_tail(b.head, b.tail, z_hint));
    lengths.push_back((b.tail - b.head).norm());
  }
  return Skeleton(parents, rest, lengths);
}

// Connected bones along the root's rest Y axis.
inline Skeleton straight_chain(const std::vector<double>& lengths, const Mat4& root_rest = Mat4::Identity()) {
  std::vector<int> parents;
  Mat4List rest;
  double y = 0.0;
  for (size_t i = 0; i < lengths.size(); ++i) {
    parents.push_back(static_cast<int>(i) - 1);
    rest.push_back(root_rest * translation(Vec3(0, y, 0)));
    y += lengths[i];
  }
  return Skeleton(parents, rest, lengths);
}

// A random serial 3D chain: random rest turns between bones (up to max_bend rad), lengths in
// [0.4, 1.2], a random root rest, and with probability offset_p a head away from the parent's tail.
inline Skeleton random_chain(Rng& g, int n, double max_bend = 0.8, double offset_p = 0.3) {
  std::vector<int> parents;
  Mat4List rest;
  std::vector<double> lengths;
  Mat4 M = affine(random_rotation(g), random_vec(g, 1.0));
  for (int i = 0; i < n; ++i) {
    const double len = uniform(g, 0.4, 1.2);
    if (i > 0) {
      Vec3 off(0, lengths.back(), 0);
      if (uniform(g, 0, 1) < offset_p) off += random_vec(g, 0.2);
      M = M * affine(axis_angle(random_unit(g), uniform(g, 0, max_bend)), off);
    }
    parents.push_back(i - 1);
    rest.push_back(M);
    lengths.push_back(len);
  }
  return Skeleton(parents, rest, lengths);
}

// A random 3-bone chain whose last bone inherits scale ALIGNED: a non-uniformly scaled frame above
// it is one PinvIK cannot differentiate exactly (Problem refuses it, naming the bone that turns in it).
inline Skeleton chain_with_aligned_tip(Rng& g) {
  Skeleton s = random_chain(g, 3);
  pinvik::Inheritance aligned;
  aligned.scale = pinvik::InheritScale::Aligned;
  s.set_inheritance(2, aligned);
  return s;
}

// Humanoid tree: hips, spine, chest, neck; two arms (upper arm, forearm, hand) off the chest with
// heads away from the chest's tail; two legs (thigh, shin, foot) off the hips. Armature Z is up.
struct Tree {
  Skeleton skel;
  std::vector<int> effectors;  // hand.L, hand.R, foot.L, foot.R
  int neck;
};
inline Tree humanoid_tree() {
  std::vector<BoneSpec> b;
  b.push_back({-1, {0, 0, 1.0}, {0, 0, 1.2}});                  // 0 hips
  b.push_back({0, {0, 0, 1.2}, {0, 0.02, 1.45}});               // 1 spine
  b.push_back({1, {0, 0.02, 1.45}, {0, 0, 1.7}});               // 2 chest
  b.push_back({2, {0, 0, 1.7}, {0, 0.02, 1.85}});               // 3 neck
  for (double side : {1.0, -1.0}) {                              // 4-6 arm.L, 7-9 arm.R
    const int chest = 2, first = static_cast<int>(b.size());
    b.push_back({chest, {0.18 * side, 0, 1.65}, {0.45 * side, 0.02, 1.62}});
    b.push_back({first, {0.45 * side, 0.02, 1.62}, {0.7 * side, -0.02, 1.6}});
    b.push_back({first + 1, {0.7 * side, -0.02, 1.6}, {0.8 * side, -0.03, 1.59}});
  }
  for (double side : {1.0, -1.0}) {                              // 10-12 leg.L, 13-15 leg.R
    const int first = static_cast<int>(b.size());
    b.push_back({0, {0.1 * side, 0, 0.95}, {0.11 * side, -0.02, 0.52}});
    b.push_back({first, {0.11 * side, -0.02, 0.52}, {0.1 * side, 0.02, 0.1}});
    b.push_back({first + 1, {0.1 * side, 0.02, 0.1}, {0.1 * side, -0.12, 0.02}});
  }
  return Tree{skeleton_from(b, Vec3::UnitY()), {6, 9, 12, 15}, 3};
}

// A 7-DOF chain of hinges, alternating twist (local Y) and bend (local X) like a 7-axis arm, on a
// slightly zig-zag rest so the twist axes are not collinear. Each joint keeps one axis (the others
// locked) with limits: twist in [-2.9, 2.9], bend in [-2.0, 2.0].
inline Skeleton hinge7() {
  std::vector<int> parents;
  Mat4List rest;
  std::vector<double> lengths{0.3, 0.5, 0.3, 0.5, 0.3, 0.4, 0.2};
  Mat4 M = Mat4::Identity();
  for (int i = 0; i < 7; ++i) {
    if (i > 0) M = M * affine(rot_x(i % 2 ? 0.3 : -0.3), Vec3(0, lengths[i - 1], 0));
    parents.push_back(i - 1);
    rest.push_back(M);
  }
  Skeleton s(parents, rest, lengths);
  for (int i = 0; i < 7; ++i) {
    pinvik::JointSettings j;
    const int axis = i % 2 == 0 ? 1 : 0;  // twist on even bones, bend on odd ones
    for (int a = 0; a < 3; ++a) j.lock[a] = a != axis;
    j.use_limit[axis] = true;
    j.min[axis] = axis == 1 ? -2.9 : -2.0;
    j.max[axis] = axis == 1 ? 2.9 : 2.0;
    s.set_ik(i, j);
  }
  return s;
}

// Random joint rotations (no location or scale) that honour the skeleton's locks (locked axes stay 0)
// and limits (sampled in 90% of the range); free swings up to `swing`, free twists up to `twist`.
inline Mat4List random_pose(Rng& g, const Skeleton& s, double swing, double twist) {
  Mat4List basis(s.bone_count(), Mat4::Identity());
  for (int b = 0; b < s.bone_count(); ++b) {
    const pinvik::JointSettings& ik = s.ik(b);
    Vec3 a(uniform(g, -swing, swing), uniform(g, -twist, twist), uniform(g, -swing, swing));
    for (int k = 0; k < 3; ++k) {
      if (ik.use_limit[k]) a[k] = 0.9 * uniform(g, ik.min[k], ik.max[k]);
      if (ik.lock[k]) a[k] = 0.0;
    }
    const double sw = std::hypot(a.x(), a.z());
    if (sw > 3.0) a.x() *= 3.0 / sw, a.z() *= 3.0 / sw;
    basis[b] = affine(joint_rotation(a), Vec3::Zero());
  }
  return basis;
}

inline std::vector<Method> iterative_methods() { return {Method::Pinv, Method::Dls, Method::Lm}; }
inline pinvik::Options options_for(Method m) {
  pinvik::Options o;
  o.method = m;
  return o;
}

// Runs f and expects std::invalid_argument whose message contains `needle`.
template <class F>
void expect_invalid(F&& f, const std::string& needle) {
  try {
    f();
    ADD_FAILURE() << "no exception; expected std::invalid_argument mentioning '" << needle << "'";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos)
        << "message '" << e.what() << "' does not mention '" << needle << "'";
  }
}

}  // namespace rigs
