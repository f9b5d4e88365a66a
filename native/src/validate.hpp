// Input checks at the core's boundary: each failure throws std::invalid_argument naming the argument.
#pragma once
#include <stdexcept>
#include <string>
#include <utility>

#include "pinvik/types.hpp"

namespace pinvik::detail {

// Messages and names are strings or callables returning one (a lambda builds it only on failure:
// these checks run on every matrix of every call, and building strings there cost more than the solve
// of a small chain's first iterations).
inline std::string text(const std::string& s) { return s; }
inline std::string text(const char* s) { return s; }
template <class F, class = decltype(std::declval<const F&>()())>
std::string text(const F& f) {
  return f();
}

template <class Message>
void require(bool ok, const Message& message) {
  if (!ok) throw std::invalid_argument(text(message));
}

inline std::string at(const std::string& name, int i) { return name + "[" + std::to_string(i) + "]"; }

template <class M, class Name>
void require_finite(const M& m, const Name& name) {
  if (!m.allFinite()) throw std::invalid_argument(text(name) + " contains a non-finite number");
}

// The largest coordinate, length or scale the core accepts (armature units). Squares and products of
// a few such numbers stay far from overflow, so finite input gives finite output.
constexpr double kMaxMagnitude = 1e12;
// The largest coordinate the input pose may reach once the bones' scales multiply down the chains.
constexpr double kMaxPose = 1e15;

template <class M, class Name>
void require_magnitude(const M& m, const Name& name) {
  require_finite(m, name);
  if (!(m.cwiseAbs().maxCoeff() <= kMaxMagnitude))
    throw std::invalid_argument(text(name) + " holds a number beyond 1e12 in magnitude; coordinates and scales that "
                                       "large would overflow");
}

// A goal rotation: finite, orthonormal to 1e-3 (it is orthonormalised after), not a reflection.
template <class Name>
void require_rotation(const Mat3& R, const Name& name) {
  require_finite(R, name);
  const double err = (R.transpose() * R - Mat3::Identity()).cwiseAbs().maxCoeff();
  if (!(err < 1e-3 && R.determinant() > 0)) throw std::invalid_argument(text(name) + " is not a rotation matrix");
}

template <class Name>
void require_affine(const Mat4& m, const Name& name) {
  require_magnitude(m, name);
  const Eigen::RowVector4d bottom = m.row(3);
  if (!((bottom - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() <= 1e-6))
    throw std::invalid_argument(text(name) + " is not an affine 4x4 matrix (last row must be 0 0 0 1)");
}

}  // namespace pinvik::detail
