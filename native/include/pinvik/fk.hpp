// Forward kinematics: Blender's PoseBone.matrix from matrix_basis for every bone.
#pragma once
#include <vector>

#include "pinvik/skeleton.hpp"

namespace pinvik {

// pose[i] = pose[parent] * offset(i) * basis[i]; a root's pose is rest(i) * basis[i] (with full
// inheritance; other modes as Skeleton::compose).
void forward_kinematics(const Skeleton& skel, const Mat4List& basis, Mat4List& pose);
Mat4List forward_kinematics(const Skeleton& skel, const Mat4List& basis);

// Validates a pose against the skeleton (count, finite, affine); names `name`.
void check_basis(const Skeleton& skel, const Mat4List& basis, const char* name);

}  // namespace pinvik
