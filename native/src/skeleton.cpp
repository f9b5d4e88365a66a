#include "pinvik/skeleton.hpp"

#include <algorithm>
#include <cmath>

#include "validate.hpp"

namespace pinvik {

using detail::at;
using detail::require;

Skeleton::Skeleton(std::vector<int> parents, Mat4List rest, std::vector<double> lengths)
    : parents_(std::move(parents)), rest_(std::move(rest)), lengths_(std::move(lengths)) {
  const int n = bone_count();
  require(static_cast<int>(rest_.size()) == n,
          "rest has " + std::to_string(rest_.size()) + " matrices, parents has " + std::to_string(n) + " bones");
  require(static_cast<int>(lengths_.size()) == n,
          "lengths has " + std::to_string(lengths_.size()) + " values, parents has " + std::to_string(n) + " bones");
  offset_.resize(n);
  for (int i = 0; i < n; ++i) {
    const int p = parents_[i];
    require(p >= -1 && p < i, at("parents", i) + " = " + std::to_string(p) +
                                  ": must be -1 or the index of an earlier bone (parents before children)");
    detail::require_affine(rest_[i], at("rest", i));
    const double det = rest_[i].topLeftCorner<3, 3>().determinant();
    require(std::isfinite(det) && std::abs(det) > 1e-12, at("rest", i) + " is singular");
    require(std::isfinite(lengths_[i]) && lengths_[i] >= 0.0 && lengths_[i] <= detail::kMaxMagnitude,
            at("lengths", i) + " = " + std::to_string(lengths_[i]) + ": must be finite, >= 0 and at most 1e12");
    offset_[i] = p < 0 ? rest_[i] : Mat4(rest_[p].inverse() * rest_[i]);
  }
  ik_.assign(n, JointSettings{});
  inherit_.assign(n, Inheritance{});
}

void Skeleton::set_inheritance(int bone, const Inheritance& how) {
  require(bone >= 0 && bone < bone_count(),
          "bone " + std::to_string(bone) + " is out of range [0, " + std::to_string(bone_count()) + ")");
  inherit_[bone] = how;
  all_full_ = std::all_of(inherit_.begin(), inherit_.end(), [](const Inheritance& i) { return i.full(); });
}

ParentFrame Skeleton::frame(int bone, const Mat4* parent_pose) const {
  const int p = parents_[bone];
  return parent_frame(inherit_[bone], offset_[bone], p < 0 ? nullptr : &rest_[p], p < 0 ? nullptr : parent_pose);
}

Mat4 Skeleton::compose(int bone, const Mat4* parent_pose, const Mat4& basis) const {
  const int p = parents_[bone];
  if (inherit_[bone].full()) return (p < 0 ? offset_[bone] : Mat4(*parent_pose * offset_[bone])) * basis;
  return apply_frame(frame(bone, parent_pose), basis);
}

void Skeleton::set_ik(int bone, const JointSettings& s) {
  require(bone >= 0 && bone < bone_count(),
          "bone " + std::to_string(bone) + " is out of range [0, " + std::to_string(bone_count()) + ")");
  const std::string b = "bone " + std::to_string(bone) + ": ";
  static const char* axis = "xyz";
  for (int a = 0; a < 3; ++a) {
    const std::string ax(1, axis[a]);
    require(std::isfinite(s.min[a]) && std::isfinite(s.max[a]), b + "min/max " + ax + " must be finite");
    require(s.min[a] <= s.max[a], b + "min " + ax + " (" + std::to_string(s.min[a]) + ") > max " + ax + " (" +
                                      std::to_string(s.max[a]) + ")");
    // 1e-6 of slack: Blender stores pi in float32 (3.1415927 > pi); values are clamped below.
    require(s.min[a] >= -M_PI - 1e-6 && s.max[a] <= M_PI + 1e-6, b + "min/max " + ax + " must lie in [-pi, pi]");
    require(std::isfinite(s.stiffness[a]) && s.stiffness[a] >= 0.0 && s.stiffness[a] < 1.0,
            b + "stiffness " + ax + " must lie in [0, 1)");
  }
  require(std::isfinite(s.stretch) && s.stretch >= 0.0 && s.stretch <= 1.0, b + "stretch must lie in [0, 1]");
  if (s.use_limit[0] && s.use_limit[2]) {  // both swing axes limited: some swing in the box must be below pi
    const double x = std::clamp(0.0, s.min[0], s.max[0]), z = std::clamp(0.0, s.min[2], s.max[2]);
    require(std::hypot(x, z) < M_PI - 1e-6, b + "the x and z limits allow no swing below pi (every rotation "
                                                "they allow reads back as other angles); widen them towards 0");
  }
  ik_[bone] = s;
  ik_[bone].min = s.min.cwiseMax(-M_PI);
  ik_[bone].max = s.max.cwiseMin(M_PI);
}

}  // namespace pinvik
