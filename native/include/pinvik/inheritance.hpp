// How a bone inherits from its parent, as Blender composes it (BKE_bone_parent_transform_calc_from_
// matrices): the bone's pose is rotscale * basis, its head loc * basis location, its axes then scaled
// by post_scale. With full inheritance all three collapse to pose(parent) * offset(bone).
#pragma once
#include "pinvik/types.hpp"

namespace pinvik {

// Bone.inherit_scale.
enum class InheritScale { Full, FixShear, Aligned, Average, None, NoneLegacy };

// Bone.use_inherit_rotation, Bone.inherit_scale, Bone.use_local_location.
struct Inheritance {
  bool rotation = true;
  InheritScale scale = InheritScale::Full;
  bool local_location = true;
  bool full() const { return rotation && scale == InheritScale::Full && local_location; }
};

struct ParentFrame {
  Mat4 rotscale = Mat4::Identity();
  Mat4 loc = Mat4::Identity();
  Vec3 post_scale = Vec3::Ones();
};

// The frame a bone's basis is applied in. offset = inv(rest(parent)) * rest(bone) (rest(bone) for a
// root, then parent_pose is null); parent_rest = rest(parent).
ParentFrame parent_frame(const Inheritance& how, const Mat4& offset, const Mat4* parent_rest, const Mat4* parent_pose);
// PoseBone.matrix for `basis` in `frame`.
Mat4 apply_frame(const ParentFrame& frame, const Mat4& basis);
// The basis that apply_frame turns into `pose` (a singular frame gives a non-finite result).
Mat4 basis_in_frame(const ParentFrame& frame, const Mat4& pose);

// Blender's orthogonalize_m4_stable about the Y axis: the X and Z columns projected off Y, then
// turned symmetrically until square; with `normalize` all three made unit, else areas kept.
Mat3 orthogonalize_stable_y(const Mat3& m, bool normalize);

}  // namespace pinvik
