// Input checks at the core's boundary: each failure throws std::invalid_argument naming the argument.
#pragma once
#include <stdexcept>
#include <string>

#include "pinvik/types.hpp"

namespace pinvik::detail {

inline void require(bool ok, const std::string& message) {
  if (!ok) throw std::invalid_argument(message);
}

inline std::string at(const std::string& name, int i) { return name + "[" + std::to_string(i) + "]"; }

template <class M>
void require_finite(const M& m, const std::string& name) {
  require(m.allFinite(), name + " contains a non-finite number");
}

// The largest coordinate, length or scale the core accepts (armature units). Squares and products of
// a few such numbers stay far from overflow, so finite input gives finite output.
constexpr double kMaxMagnitude = 1e12;
// The largest coordinate the input pose may reach once the bones' scales multiply down the chains.
constexpr double kMaxPose = 1e15;

template <class M>
void require_magnitude(const M& m, const std::string& name) {
  require_finite(m, name);
  require(m.cwiseAbs().maxCoeff() <= kMaxMagnitude,
          name + " holds a number beyond 1e12 in magnitude; coordinates and scales that large would overflow");
}

// A goal rotation: finite, orthonormal to 1e-3 (it is orthonormalised after), not a reflection.
inline void require_rotation(const Mat3& R, const std::string& name) {
  require_finite(R, name);
  const double err = (R.transpose() * R - Mat3::Identity()).cwiseAbs().maxCoeff();
  require(err < 1e-3 && R.determinant() > 0, name + " is not a rotation matrix");
}

inline void require_affine(const Mat4& m, const std::string& name) {
  require_magnitude(m, name);
  const Eigen::RowVector4d bottom = m.row(3);
  require((bottom - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() <= 1e-6,
          name + " is not an affine 4x4 matrix (last row must be 0 0 0 1)");
}

}  // namespace pinvik::detail
