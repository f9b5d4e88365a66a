// Rotation helpers: SO(3) exp/log, the swing-twist angles the joint limits are stated in, and the split
// of a Blender matrix_basis into location, rotation and scale.
//
// A bone's rotation relative to rest is R = S(x, z) * T(y): T is the twist about the bone's local Y
// (angle y), S the swing exp([x, 0, z]) with an axis in the local XZ plane. (x, y, z) are the DOF
// values the solver moves and the limits bound, the same split Blender's Standard solver uses.
#pragma once
#include "pinvik/types.hpp"

namespace pinvik {

Mat3 hat(const Vec3& w);              // [w]x, the cross-product matrix
Mat3 so3_exp(const Vec3& w);
Vec3 so3_log(const Mat3& R);          // angle in [0, pi]
Mat3 so3_left_jacobian(const Vec3& w);  // d exp(w) = [J_l(w) dw]x exp(w)

// (x, y, z) of R = exp([x,0,z]) * rotY(y); twist y in (-pi, pi], swing norm <= pi.
Vec3 swing_twist_angles(const Quat& q);
Quat swing_twist_quat(const Vec3& angles);

// matrix_basis = Translation(location) * Rotation * Scale(scale), as Blender composes it.
struct BasisParts {
  Vec3 location;
  Quat rotation;
  Vec3 scale;
};
BasisParts split_basis(const Mat4& basis);
// Blender's scale of a linear part: its column lengths, all three negated on a negative determinant.
Vec3 signed_scale(const Mat3& A);
// Rebuilds a basis from `original` with its rotation replaced by R and its scale multiplied by
// `stretch` (Blender's IK stretch scales a bone uniformly): translation column and bottom row are
// copied bit for bit.
Mat4 replace_rotation(const Mat4& original, const BasisParts& parts, const Mat3& R, double stretch);

// How far A is from a rotation times a uniform scale: max |A^T A - c2 I| with c2 = tr(A^T A) / 3 (the
// squared scale it would have), to compare against a tolerance times c2. Every "is this frame
// similar?" test of the core goes through it.
double off_similarity(const Mat3& A, double& c2);

// The orthonormal rotation nearest a (possibly scaled) 3x3 matrix.
Mat3 orthonormalize(const Mat3& A);

}  // namespace pinvik
