#include "pinvik/rotation.hpp"

#include <cmath>

#include <Eigen/SVD>

namespace pinvik {
Mat3 hat(const Vec3& w) {
  Mat3 W;
  W << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
  return W;
}

namespace {

// 2 * atan2(|v|, w) / |v|, the factor that turns a unit quaternion's vector part into its log.
double log_factor(double vnorm, double w) {
  if (vnorm < 1e-12) return 2.0 / w;  // w ~ 1 here
  return 2.0 * std::atan2(vnorm, w) / vnorm;
}

}  // namespace

Mat3 so3_exp(const Vec3& w) {
  const double t = w.norm();
  if (t < 1e-300) return Mat3::Identity();
  return Eigen::AngleAxisd(t, w / t).toRotationMatrix();
}

Vec3 so3_log(const Mat3& R) {
  Quat q(R);
  q.normalize();
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const Vec3 v = q.vec();
  return v * log_factor(v.norm(), q.w());
}

Mat3 so3_left_jacobian(const Vec3& w) {
  const double t = w.norm();
  const Mat3 W = hat(w);
  double a, b;  // (1 - cos t) / t^2, (t - sin t) / t^3
  if (t < 1e-4) {
    const double t2 = t * t;
    a = 0.5 - t2 / 24.0;
    b = 1.0 / 6.0 - t2 / 120.0;
  } else {
    a = (1.0 - std::cos(t)) / (t * t);
    b = (t - std::sin(t)) / (t * t * t);
  }
  return Mat3::Identity() + a * W + b * W * W;
}

Vec3 swing_twist_angles(const Quat& q_in) {
  Quat q = q_in.normalized();
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const double n = std::sqrt(q.w() * q.w() + q.y() * q.y());  // |q| = 1: no overflow for hypot to guard
  double twist = 0.0;
  Quat swing = q;
  if (n > 1e-12) {
    const double c = q.w() / n, s = q.y() / n;
    twist = 2.0 * std::atan2(s, c);
    // swing = q * conj(twist): its y part vanishes, its w is n >= 0.
    swing = Quat(n, q.x() * c + q.z() * s, 0.0, q.z() * c - q.x() * s);
  }
  const Vec3 v(swing.x(), 0.0, swing.z());
  const Vec3 phi = v * log_factor(v.norm(), swing.w());
  return Vec3(phi.x(), twist, phi.z());
}

Quat swing_twist_quat(const Vec3& a) {
  const Vec3 phi(a.x(), 0.0, a.z());
  const double t = phi.norm();
  Quat swing = Quat::Identity();
  if (t > 1e-300) swing = Quat(Eigen::AngleAxisd(t, phi / t));
  const Quat twist(Eigen::AngleAxisd(a.y(), Vec3::UnitY()));
  return swing * twist;
}

double off_similarity(const Mat3& A, double& c2) {
  const Mat3 AtA = A.transpose() * A;
  c2 = AtA.trace() / 3.0;
  return (AtA - c2 * Mat3::Identity()).cwiseAbs().maxCoeff();
}

Mat3 orthonormalize(const Mat3& A) {
  // The polar factor U V^T (the nearest rotation; for a scaled rotation its rotation), negated for a
  // negative determinant as Blender negates all three sizes. Differentiable, see Problem::jacobian.
  for (int c = 0; c < 3; ++c)
    if (!(A.col(c).norm() > 1e-300)) return Mat3::Identity();
  // Fast path, the usual case: a rotation times a uniform scale is its own polar factor, scaled.
  double c2;
  const double off = off_similarity(A, c2);
  if (off <= 1e-13 * c2) {
    Mat3 R = A / std::sqrt(c2);
    if (R.determinant() < 0) R = -R;
    return R;
  }
  // Nearly so (Blender's float32 matrices: 1e-7 off): Newton's iteration for the polar factor,
  // R <- (R + R^-T) / 2, converges quadratically to the same U V^T, at a tenth of an SVD's cost.
  if (off <= 1e-4 * c2) {
    Mat3 R = A / std::sqrt(c2);
    for (int i = 0; i < 8; ++i) {
      const Mat3 next = 0.5 * (R + Mat3(R.inverse().transpose()));
      const double change = (next - R).cwiseAbs().maxCoeff();
      R = next;
      if (change <= 1e-8) break;  // quadratic: the error left is about change^2, below rounding
    }
    if (R.determinant() < 0) R = -R;
    return R;
  }
  Eigen::JacobiSVD<Mat3> svd(A, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 R = svd.matrixU() * svd.matrixV().transpose();
  if (R.determinant() < 0) R = -R;
  return R;
}

Vec3 signed_scale(const Mat3& A) {
  Vec3 s = A.colwise().norm().transpose();
  if (A.determinant() < 0) s = -s;  // Blender negates all three sizes
  return s;
}

BasisParts split_basis(const Mat4& basis) {
  BasisParts p;
  p.location = basis.block<3, 1>(0, 3);
  const Mat3 A = basis.topLeftCorner<3, 3>();
  p.scale = signed_scale(A);
  Mat3 R = Mat3::Identity();
  if (p.scale.cwiseAbs().minCoeff() > 1e-300) R = orthonormalize(A * p.scale.cwiseInverse().asDiagonal());
  p.rotation = Quat(R).normalized();
  return p;
}

Mat4 replace_rotation(const Mat4& original, const BasisParts& parts, const Mat3& R, double stretch) {
  Mat4 out = original;
  out.topLeftCorner<3, 3>() = R * (parts.scale * stretch).asDiagonal();
  return out;
}

}  // namespace pinvik
