#include "pinvik/channels.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "pinvik/rotation.hpp"

namespace pinvik {
namespace {

// Shepperd's method: divide by the largest of 4w^2, 4x^2, 4y^2, 4z^2 (trace or a diagonal entry decides).
Eigen::Vector4d quaternion_of(const Mat3& R) {
  const double t = R.trace();
  const double cand[4] = {t, R(0, 0), R(1, 1), R(2, 2)};
  const int k = static_cast<int>(std::max_element(cand, cand + 4) - cand);  // the first largest
  Eigen::Vector4d q;  // w, x, y, z
  if (k == 0) {
    const double s = 2.0 * std::sqrt(1.0 + t);
    q << 0.25 * s, (R(2, 1) - R(1, 2)) / s, (R(0, 2) - R(2, 0)) / s, (R(1, 0) - R(0, 1)) / s;
  } else {
    const int i = k - 1, j = (i + 1) % 3, l = (i + 2) % 3;
    const double s = 2.0 * std::sqrt(1.0 + R(i, i) - R(j, j) - R(l, l));
    q[0] = (R(l, j) - R(j, l)) / s;
    q[1 + i] = 0.25 * s;
    q[1 + j] = (R(j, i) + R(i, j)) / s;
    q[1 + l] = (R(l, i) + R(i, l)) / s;
  }
  q /= q.norm();
  if (!q.allFinite()) {  // a sheared or degenerate basis: the rotation nearest it
    const Quat e(orthonormalize(R));
    q << e.w(), e.x(), e.y(), e.z();
  }
  return q;
}

// x, y, z angles for Blender's order "ijk" (R = R_k R_j R_i).
Vec3 euler_of(const Mat3& R, const int axes[3]) {
  const int i = axes[0], j = axes[1], k = axes[2];
  const double parity = (j - i + 3) % 3 == 1 ? 1.0 : -1.0;  // even permutations: XYZ, YZX, ZXY
  Vec3 out;
  out[j] = std::asin(std::clamp(-parity * R(k, i), -1.0, 1.0));
  out[i] = std::atan2(parity * R(k, j), R(k, k));
  out[k] = std::atan2(parity * R(j, i), R(i, i));
  return out;
}

// numpy.unwrap's correction for a step d: a multiple of 2 pi that brings a jump of more than pi back
// within pi.
double unwrap_correction(double d) {
  if (std::abs(d) < M_PI) return 0.0;
  double dd = std::fmod(d + M_PI, 2.0 * M_PI);
  if (dd < 0) dd += 2.0 * M_PI;
  dd -= M_PI;
  if (dd == -M_PI && d > 0) dd = M_PI;
  return dd - d;
}

}  // namespace

RotationMode parse_rotation_mode(const std::string& name) {
  static const std::pair<const char*, RotationMode> names[] = {
      {"QUATERNION", RotationMode::Quaternion}, {"AXIS_ANGLE", RotationMode::AxisAngle}, {"XYZ", RotationMode::XYZ},
      {"XZY", RotationMode::XZY}, {"YXZ", RotationMode::YXZ}, {"YZX", RotationMode::YZX},
      {"ZXY", RotationMode::ZXY}, {"ZYX", RotationMode::ZYX}};
  for (const auto& [n, m] : names)
    if (name == n) return m;
  throw std::invalid_argument("mode must be 'QUATERNION', 'AXIS_ANGLE' or an Euler order such as 'XYZ', not '" +
                              name + "'");
}

int channel_count(RotationMode mode) {
  return mode == RotationMode::Quaternion || mode == RotationMode::AxisAngle ? 4 : 3;
}

Mat3 basis_rotation(const Mat4& basis, Vec3* scale) {
  const Mat3 A = basis.topLeftCorner<3, 3>();
  const Vec3 s = signed_scale(A);
  if (scale) *scale = s;
  if (!(s.cwiseAbs().minCoeff() > 1e-300)) return orthonormalize(A);  // a zero scale: no rotation to divide out
  return A * s.cwiseInverse().asDiagonal();
}

std::vector<double> rotation_channels(const Mat4List& basis, int frames, RotationMode mode,
                                      const std::vector<double>& previous) {
  if (frames <= 0 || basis.size() % frames != 0)
    throw std::invalid_argument("basis must hold frames x bones matrices");
  const int bones = static_cast<int>(basis.size() / frames), C = channel_count(mode);
  if (!previous.empty() && previous.size() != static_cast<size_t>(bones) * C)
    throw std::invalid_argument("previous must hold bones x " + std::to_string(C) + " values");
  std::vector<double> out(basis.size() * C);
  const auto at = [&](int f, int b) { return out.data() + (static_cast<size_t>(f) * bones + b) * C; };
  if (mode == RotationMode::Quaternion || mode == RotationMode::AxisAngle) {
    for (int b = 0; b < bones; ++b) {
      Eigen::Vector4d last = Eigen::Vector4d::Zero();
      bool have = mode == RotationMode::Quaternion && !previous.empty();
      if (have) last = Eigen::Map<const Eigen::Vector4d>(previous.data() + static_cast<size_t>(b) * C);
      for (int f = 0; f < frames; ++f) {
        Eigen::Vector4d q = quaternion_of(basis_rotation(basis[static_cast<size_t>(f) * bones + b]));
        if (have && q.dot(last) < 0) q = -q;
        last = q, have = true;
        double* o = at(f, b);
        if (mode == RotationMode::Quaternion) {
          std::copy(q.data(), q.data() + 4, o);
        } else {
          o[0] = 2.0 * std::acos(std::clamp(q[0], -1.0, 1.0));
          const Vec3 v = q.tail<3>();
          const double n = v.norm();
          const Vec3 axis = n > 1e-12 ? Vec3(v / n) : Vec3::UnitY();
          std::copy(axis.data(), axis.data() + 3, o + 1);
        }
      }
    }
    return out;
  }
  static const int orders[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  const int* axes = orders[static_cast<int>(mode) - static_cast<int>(RotationMode::XYZ)];
  for (int b = 0; b < bones; ++b) {  // as numpy.unwrap: each angle plus the corrections summed so far
    Vec3 before = Vec3::Zero(), shift = Vec3::Zero();
    bool have = !previous.empty();
    if (have) before = Eigen::Map<const Vec3>(previous.data() + static_cast<size_t>(b) * C);
    for (int f = 0; f < frames; ++f) {
      const Vec3 e = euler_of(basis_rotation(basis[static_cast<size_t>(f) * bones + b]), axes);
      if (have)
        for (int c = 0; c < 3; ++c) shift[c] += unwrap_correction(e[c] - before[c]);
      before = e, have = true;
      const Vec3 v = e + shift;
      std::copy(v.data(), v.data() + 3, at(f, b));
    }
  }
  return out;
}

std::vector<double> basis_scales(const Mat4List& basis) {
  std::vector<double> out(basis.size() * 3);
  for (size_t i = 0; i < basis.size(); ++i) {
    Vec3 s;
    basis_rotation(basis[i], &s);
    std::copy(s.data(), s.data() + 3, out.data() + 3 * i);
  }
  return out;
}

std::vector<double> frame_turns(const Mat4List& basis, int frames) {
  if (frames <= 0 || basis.size() % frames != 0)
    throw std::invalid_argument("basis must hold frames x bones matrices");
  const size_t bones = basis.size() / frames;
  std::vector<Mat3> R(basis.size());
  for (size_t i = 0; i < basis.size(); ++i) R[i] = basis_rotation(basis[i]);
  std::vector<double> out(frames > 1 ? (frames - 1) * bones : 0);
  for (size_t i = 0; i < out.size(); ++i) {
    const double trace = (R[i].transpose() * R[i + bones]).trace();  // tr(R_f^T R_f+1) = 1 + 2 cos(angle)
    out[i] = std::acos(std::clamp((trace - 1.0) / 2.0, -1.0, 1.0));
  }
  return out;
}

}  // namespace pinvik
