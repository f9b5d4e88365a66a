// Forward kinematics: Blender's PoseBone.matrix from matrix_basis for every bone.
#pragma once
#include <vector>

#include "pinvik/skeleton.hpp"

namespace pinvik {

// pose[i] = pose[parent] * offset(i) * basis[i]; a root's pose is rest(i) * basis[i] (with full
// inheritance; other modes as Skeleton::compose).
void forward_kinematics(const Skeleton& skel, const Mat4List& basis, Mat4List& pose);
Mat4List forward_kinematics(const Skeleton& skel, const Mat4List& basis);

// (frames - 1) x bones.size(): the angle (radians, [0, pi]) each of `bones` turns from one frame to the
// next in the space of its anchor (anchors[i]: a bone, or -1 for the armature), its pose by FK of
// `basis` (frames x the skeleton's bones, frame-major). What a bake's pop count measures: the turn an
// animator sees relative to what the chain hangs from. Validates the bones, anchors and bases, naming them.
std::vector<double> anchored_turns(const Skeleton& skel, const Mat4List& basis, int frames,
                                   const std::vector<int>& bones, const std::vector<int>& anchors);

// Validates a pose against the skeleton (count, finite, affine); names `name`.
void check_basis(const Skeleton& skel, const Mat4List& basis, const char* name);

}  // namespace pinvik
