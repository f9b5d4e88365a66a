// Rotation helpers: swing-twist angles, SO(3) exp/log and left Jacobian, basis split/recompose.
#include "rigs.hpp"

using namespace rigs;
using pinvik::orthonormalize;
using pinvik::replace_rotation;
using pinvik::so3_exp;
using pinvik::so3_left_jacobian;
using pinvik::so3_log;
using pinvik::split_basis;
using pinvik::swing_twist_angles;
using pinvik::swing_twist_quat;

namespace {

double mat_err(const Mat3& a, const Mat3& b) { return (a - b).cwiseAbs().maxCoeff(); }

// Random angles with swing norm in [0, max_swing] and twist in [-max_twist, max_twist].
Vec3 random_angles(Rng& g, double max_swing, double max_twist) {
  const double phi = uniform(g, -kPi, kPi), r = uniform(g, 0, max_swing);
  return Vec3(r * std::cos(phi), uniform(g, -max_twist, max_twist), r * std::sin(phi));
}

}  // namespace

TEST(Rotation, SwingTwistQuatMatchesDefinition) {
  Rng g(201);
  for (int i = 0; i < 200; ++i) {
    const Vec3 a = random_angles(g, 3.0, 3.0);
    const Quat q = swing_twist_quat(a);
    EXPECT_NEAR(q.norm(), 1.0, 1e-14);
    EXPECT_LE(mat_err(q.toRotationMatrix(), joint_rotation(a)), 1e-13) << a.transpose();
  }
  // Pure twist and pure swing.
  EXPECT_LE(mat_err(swing_twist_quat(Vec3(0, 0.7, 0)).toRotationMatrix(), rot_y(0.7)), 1e-15);
  EXPECT_LE(mat_err(swing_twist_quat(Vec3(0.7, 0, 0)).toRotationMatrix(), rot_x(0.7)), 1e-15);
  EXPECT_LE(mat_err(swing_twist_quat(Vec3(0, 0, -0.7)).toRotationMatrix(), rot_z(-0.7)), 1e-15);
  EXPECT_LE(mat_err(swing_twist_quat(Vec3::Zero()).toRotationMatrix(), Mat3::Identity()), 0.0);
}

TEST(Rotation, SwingTwistQuatInvertsAnglesOfRandomQuaternions) {
  Rng g(202);
  for (int i = 0; i < 2000; ++i) {
    const Quat q = random_quat(g);
    const Vec3 a = swing_twist_angles(q);
    ASSERT_TRUE(a.allFinite());
    EXPECT_GT(a.y(), -kPi - 1e-12);
    EXPECT_LE(a.y(), kPi + 1e-12);
    EXPECT_LE(std::hypot(a.x(), a.z()), kPi + 1e-12);
    const Quat r = swing_twist_quat(a);
    EXPECT_NEAR(std::abs(q.dot(r)), 1.0, 1e-12) << "q = " << q.coeffs().transpose() << " angles " << a.transpose();
    EXPECT_LE(mat_err(joint_rotation(a), q.toRotationMatrix()), 1e-12);
  }
  // A quaternion given with negative w, and an unnormalised one, are the same rotation.
  const Quat q = random_quat(g);
  const Quat neg(-q.w(), -q.x(), -q.y(), -q.z());
  const Quat big(3 * q.w(), 3 * q.x(), 3 * q.y(), 3 * q.z());
  EXPECT_LE((swing_twist_angles(neg) - swing_twist_angles(q)).norm(), 1e-12);
  EXPECT_LE((swing_twist_angles(big) - swing_twist_angles(q)).norm(), 1e-12);
}

TEST(Rotation, AnglesRoundTrip) {
  Rng g(203);
  for (int i = 0; i < 2000; ++i) {
    const Vec3 a = random_angles(g, kPi - 1e-3, kPi - 1e-3);
    const Vec3 b = swing_twist_angles(swing_twist_quat(a));
    EXPECT_LE((a - b).norm(), 1e-9) << a.transpose() << " -> " << b.transpose();
  }
  // Tiny swings and the identity.
  for (double s : {0.0, 1e-14, 1e-9, 1e-6}) {
    const Vec3 a(s, 0.4, -s);
    EXPECT_LE((swing_twist_angles(swing_twist_quat(a)) - a).norm(), 1e-13) << s;
  }
}

TEST(Rotation, ExpMatchesRodrigues) {
  Rng g(204);
  for (int i = 0; i < 200; ++i) {
    const Vec3 axis = random_unit(g);
    const double t = uniform(g, 0, 2 * kPi);
    EXPECT_LE(mat_err(so3_exp(axis * t), axis_angle(axis, t)), 1e-13);
  }
  EXPECT_LE(mat_err(so3_exp(Vec3::Zero()), Mat3::Identity()), 0.0);
  EXPECT_LE(mat_err(so3_exp(Vec3(1e-10, 0, 0)), rot_x(1e-10)), 1e-16);
}

TEST(Rotation, LogExpRoundTrip) {
  Rng g(205);
  for (int i = 0; i < 1000; ++i) {
    // |w| < pi: log(exp(w)) = w.
    const Vec3 w = random_unit(g) * uniform(g, 0, kPi - 1e-6);
    EXPECT_LE((so3_log(axis_angle(w.normalized(), w.norm())) - w).norm(), 1e-9) << w.transpose();
    // Any rotation: exp(log(R)) = R with |log R| <= pi.
    const Mat3 R = random_rotation(g);
    const Vec3 v = so3_log(R);
    EXPECT_LE(v.norm(), kPi + 1e-12);
    EXPECT_LE(mat_err(so3_exp(v), R), 1e-12);
  }
  for (double t : {0.0, 1e-12, 1e-7, kPi - 1e-9}) {
    const Vec3 w = Vec3(0.6, -0.8, 0) * t;
    EXPECT_LE((so3_log(axis_angle(Vec3(0.6, -0.8, 0), t)) - w).norm(), 1e-9) << t;
  }
  // A rotation by exactly pi: the log has norm pi and maps back.
  const Vec3 v = so3_log(rot_z(kPi));
  EXPECT_NEAR(v.norm(), kPi, 1e-9);
  EXPECT_LE(mat_err(so3_exp(v), rot_z(kPi)), 1e-12);
}

// d exp(w) = [J_l(w) dw]x exp(w): column i of J_l(w) is log(exp(w + h e_i) exp(w - h e_i)^T) / 2h.
TEST(Rotation, LeftJacobianMatchesFiniteDifferences) {
  Rng g(206);
  std::vector<Vec3> ws;
  for (double t : {0.0, 1e-6, 5e-5, 2e-4, 1e-3, 0.5, 1.5, 2.5, 3.0}) ws.push_back(random_unit(g) * t);
  for (int i = 0; i < 20; ++i) ws.push_back(random_unit(g) * uniform(g, 0, 3.0));
  const double h = 1e-5;
  for (const Vec3& w : ws) {
    const Mat3 Jl = so3_left_jacobian(w);
    for (int i = 0; i < 3; ++i) {
      const Vec3 d = Vec3::Unit(i) * h;
      const Mat3 Rp = axis_angle(w + d, (w + d).norm());
      const Mat3 Rm = axis_angle(w - d, (w - d).norm());
      const Vec3 fd = so3_log(Rp * Rm.transpose()) / (2 * h);
      EXPECT_LE((Jl.col(i) - fd).norm(), 1e-8) << "w = " << w.transpose() << " column " << i;
    }
  }
}

// B = T(loc) R S: the split gives loc exactly, R and S (positive scale).
TEST(Rotation, SplitBasisRecoversLocationRotationScale) {
  Rng g(207);
  for (int i = 0; i < 200; ++i) {
    const Vec3 loc = random_vec(g, 5), scale(uniform(g, 0.2, 3), uniform(g, 0.2, 3), uniform(g, 0.2, 3));
    const Mat3 R = random_rotation(g);
    const pinvik::BasisParts p = split_basis(trs(loc, R, scale));
    EXPECT_TRUE(p.location == loc);
    EXPECT_LE((p.scale - scale).norm(), 1e-12);
    EXPECT_LE(mat_err(p.rotation.toRotationMatrix(), R), 1e-12);
  }
}

// replace_rotation keeps location (bit for bit), the bottom row and the scale, also for a negative
// determinant (Blender then reports all three sizes negative), and puts the new rotation in.
TEST(Rotation, ReplaceRotationKeepsLocationAndScale) {
  Rng g(208);
  for (int i = 0; i < 300; ++i) {
    Vec3 scale(uniform(g, 0.2, 3), uniform(g, 0.2, 3), uniform(g, 0.2, 3));
    const int flips = i % 4;  // 0..3 negative axes; odd counts give a negative determinant
    for (int k = 0; k < flips; ++k) scale[k] = -scale[k];
    const Vec3 loc = random_vec(g, 5);
    const Mat4 B = trs(loc, random_rotation(g), scale);
    const bool negative = B.topLeftCorner<3, 3>().determinant() < 0;
    const pinvik::BasisParts p = split_basis(B);
    EXPECT_TRUE(p.location == loc);
    EXPECT_LE((p.scale.cwiseAbs() - scale.cwiseAbs()).norm(), 1e-12);
    if (negative) {
      EXPECT_TRUE((p.scale.array() < 0).all()) << p.scale.transpose();
    }
    EXPECT_NEAR(p.rotation.toRotationMatrix().determinant(), 1.0, 1e-12);
    // The split recomposes to the input.
    const Mat4 same = replace_rotation(B, p, p.rotation.toRotationMatrix(), 1.0);
    EXPECT_LE((same - B).cwiseAbs().maxCoeff(), 1e-12);

    // A new rotation: location and bottom row bit for bit, scale kept, the rotation is q.
    const Quat q = random_quat(g);
    const Mat4 out = replace_rotation(B, p, q.toRotationMatrix(), 1.0);
    EXPECT_TRUE(out.col(3) == B.col(3));
    EXPECT_TRUE(out.row(3) == B.row(3));
    const pinvik::BasisParts o = split_basis(out);
    EXPECT_TRUE(o.location == loc);
    EXPECT_LE((o.scale - p.scale).norm(), 1e-12);
    EXPECT_NEAR(std::abs(o.rotation.dot(q)), 1.0, 1e-12);
    EXPECT_EQ((out.topLeftCorner<3, 3>().determinant() < 0), negative);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(out.col(c).head<3>().norm(), std::abs(scale[c]), 1e-12);

    // Stretch multiplies every column's length (Blender's IK stretch is uniform), keeps the rotation.
    const Mat4 st = replace_rotation(B, p, q.toRotationMatrix(), 1.5);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(st.col(c).head<3>().norm(), 1.5 * std::abs(scale[c]), 1e-12);
    EXPECT_NEAR(std::abs(split_basis(st).rotation.dot(q)), 1.0, 1e-12);
    EXPECT_TRUE(st.col(3) == B.col(3));
  }
}

TEST(Rotation, OrthonormalizeRemovesScale) {
  Rng g(209);
  for (int i = 0; i < 100; ++i) {
    const Mat3 R = random_rotation(g);
    const Vec3 s(uniform(g, 0.1, 4), uniform(g, 0.1, 4), uniform(g, 0.1, 4));
    EXPECT_LE(mat_err(orthonormalize(R * s.asDiagonal()), R), 1e-12);
    // Slightly non-orthogonal input gives a proper rotation close to the polar factor.
    const Mat3 A = R + 1e-4 * random_matx(g, 3, 3);
    const Mat3 O = orthonormalize(A);
    EXPECT_LE(mat_err(O.transpose() * O, Mat3::Identity()), 1e-12);
    EXPECT_NEAR(O.determinant(), 1.0, 1e-12);
    EXPECT_LE(mat_err(O, polar_rotation(A)), 1e-3);
  }
}
