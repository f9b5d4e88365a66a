// The bone tree in Blender's conventions: rest = Bone.matrix_local, length = Bone.length, and each
// bone's IK settings as Blender's pose bones carry them.
#pragma once
#include <array>
#include <vector>

#include "pinvik/inheritance.hpp"
#include "pinvik/types.hpp"

namespace pinvik {

// Per-axis IK settings of one bone; axes are the bone's local X, Y (twist), Z.
struct JointSettings {
  std::array<bool, 3> lock{{false, false, false}};       // lock_ik_x/y/z
  std::array<bool, 3> use_limit{{false, false, false}};  // use_ik_limit_x/y/z
  Vec3 min = Vec3::Zero();                               // ik_min_*, radians, relative to rest
  Vec3 max = Vec3::Zero();                               // ik_max_*
  Vec3 stiffness = Vec3::Zero();                         // ik_stiffness_*, in [0, 1)
  double stretch = 0.0;                                  // ik_stretch, in [0, 1]; 0 = rigid
};

class Skeleton {
 public:
  // Throws std::invalid_argument naming `parents`, `rest` or `lengths` on bad input.
  Skeleton(std::vector<int> parents, Mat4List rest, std::vector<double> lengths);

  int bone_count() const { return static_cast<int>(parents_.size()); }
  int parent(int bone) const { return parents_[bone]; }
  const std::vector<int>& parents() const { return parents_; }
  const Mat4& rest(int bone) const { return rest_[bone]; }
  double length(int bone) const { return lengths_[bone]; }
  // inv(rest_parent) * rest_bone, or rest_bone for a root: the constant factor of FK.
  const Mat4& offset(int bone) const { return offset_[bone]; }

  void set_ik(int bone, const JointSettings& settings);  // validates, names the bone
  const JointSettings& ik(int bone) const { return ik_[bone]; }

  // How the bone inherits from its parent (default: fully, as pose(parent) * offset).
  void set_inheritance(int bone, const Inheritance& how);
  const Inheritance& inheritance(int bone) const { return inherit_[bone]; }
  bool all_full() const { return all_full_; }
  // PoseBone.matrix of `bone` for its basis, given its parent's pose (ignored for a root).
  Mat4 compose(int bone, const Mat4* parent_pose, const Mat4& basis) const;
  ParentFrame frame(int bone, const Mat4* parent_pose) const;

 private:
  std::vector<int> parents_;
  Mat4List rest_;
  std::vector<double> lengths_;
  Mat4List offset_;
  std::vector<JointSettings> ik_;
  std::vector<Inheritance> inherit_;
  bool all_full_ = true;
};

}  // namespace pinvik
