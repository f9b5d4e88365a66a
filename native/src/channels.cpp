#include "pinvik/channels.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "pinvik/rotation.hpp"

namespace pinvik {
namespace {

// Shepperd's method: the row of q q^T whose diagonal entry is the largest of 4w^2, 4x^2, 4y^2, 4z^2
// (trace or a diagonal entry decides), scaled to unit length.
Eigen::Vector4d quaternion_of(const Mat3& R) {
  const double t = R.trace();
  const double cand[4] = {t, R(0, 0), R(1, 1), R(2, 2)};
  const int k = static_cast<int>(std::max_element(cand, cand + 4) - cand);  // the first largest
  Eigen::Vector4d q;  // w, x, y, z; unnormalised: one sqrt and one division below make it unit
  if (k == 0) {
    q << 1.0 + t, R(2, 1) - R(1, 2), R(0, 2) - R(2, 0), R(1, 0) - R(0, 1);
  } else {
    const int i = k - 1, j = (i + 1) % 3, l = (i + 2) % 3;
    q[0] = R(l, j) - R(j, l);
    q[1 + i] = 1.0 + R(i, i) - R(j, j) - R(l, l);
    q[1 + j] = R(j, i) + R(i, j);
    q[1 + l] = R(l, i) + R(i, l);
  }
  q *= 1.0 / q.norm();
  // The row's largest entry is at least 1 for any finite R, so only a non-finite R (which callers
  // refuse) gets here; kept so that nothing non-finite can come out.
  if (!q.allFinite()) {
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

Mat3 basis_rotation(const Mat3& A, Vec3* scale) {
  const Vec3 s = signed_scale(A);
  if (scale) *scale = s;
  if (!(s.cwiseAbs().minCoeff() > 1e-300)) return orthonormalize(A);  // a zero scale: no rotation to divide out
  return A * s.cwiseInverse().asDiagonal();
}

// Each bone's values continuous from its last ones: a quaternion's sign, an Euler angle's unwrapping.
void rotation_channels(const BasisRows& basis, RotationMode mode, const std::vector<double>& previous, double* out) {
  const int bones = basis.count(), C = channel_count(mode);
  if (!previous.empty() && previous.size() != static_cast<size_t>(bones) * C)
    throw std::invalid_argument("previous must hold bones x " + std::to_string(C) + " values");
  if (mode == RotationMode::Quaternion || mode == RotationMode::AxisAngle) {
    const bool quaternion = mode == RotationMode::Quaternion;
    for (int b = 0; b < bones; ++b) {
      Eigen::Vector4d last = Eigen::Vector4d::Zero();
      bool have = quaternion && !previous.empty();
      if (have) last = Eigen::Map<const Eigen::Vector4d>(previous.data() + 4 * b);
      double* o = out + 4 * b;
      for (int f = 0; f < basis.frames; ++f, o += 4 * bones) {
        Eigen::Vector4d q = quaternion_of(basis_rotation(basis.linear(f, b)));
        if (have && q.dot(last) < 0) q = -q;
        last = q, have = true;
        if (quaternion) {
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
    return;
  }
  static const int orders[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  const int* axes = orders[static_cast<int>(mode) - static_cast<int>(RotationMode::XYZ)];
  // As numpy.unwrap: each angle plus the corrections summed so far.
  std::vector<Vec3> before(bones, Vec3::Zero()), shift(bones, Vec3::Zero());
  bool have = !previous.empty();
  for (int b = 0; have && b < bones; ++b) before[b] = Eigen::Map<const Vec3>(previous.data() + 3 * b);
  for (int f = 0; f < basis.frames; ++f, have = true) {
    for (int b = 0; b < bones; ++b, out += 3) {
      const Vec3 e = euler_of(basis_rotation(basis.linear(f, b)), axes);
      if (have)
        for (int c = 0; c < 3; ++c) shift[b][c] += unwrap_correction(e[c] - before[b][c]);
      before[b] = e;
      const Vec3 v = e + shift[b];
      std::copy(v.data(), v.data() + 3, out);
    }
  }
}

void basis_scales(const BasisRows& basis, double* out) {
  for (int f = 0; f < basis.frames; ++f)
    for (int b = 0; b < basis.count(); ++b, out += 3) {
      Vec3 s;
      basis_rotation(basis.linear(f, b), &s);
      std::copy(s.data(), s.data() + 3, out);
    }
}

void frame_turns(const BasisRows& basis, double* out) {
  const int bones = basis.count();
  std::vector<Mat3> last(bones);
  for (int f = 0; f < basis.frames; ++f)
    for (int b = 0; b < bones; ++b) {
      const Mat3 R = basis_rotation(basis.linear(f, b));
      if (f > 0) {
        const double trace = (last[b].transpose() * R).trace();  // tr(R_f^T R_f+1) = 1 + 2 cos(angle)
        *out++ = std::acos(std::clamp((trace - 1.0) / 2.0, -1.0, 1.0));
      }
      last[b] = R;
    }
}

}  // namespace pinvik
