// What baked bases become as keys: rotation channel values in any of Blender's rotation modes, scales,
// and the angle each bone turns between frames, for many frames and bones in one pass. Values are
// continuous across frames (quaternions in the hemisphere of the frame before, Euler angles without
// jumps over pi), so keys interpolate cleanly.
#pragma once
#include <string>
#include <vector>

#include "pinvik/types.hpp"

namespace pinvik {

enum class RotationMode { Quaternion, AxisAngle, XYZ, XZY, YXZ, YZX, ZXY, ZYX };
RotationMode parse_rotation_mode(const std::string& name);  // Blender's names: "QUATERNION", "ZXY", ...
int channel_count(RotationMode mode);                       // 4 (w, x, y, z / angle, x, y, z) or 3

// The rotation of a basis's 3x3 part: its columns divided by their lengths, all negated on a negative
// determinant (Blender negates all three sizes); `scale` gets those signed lengths. A zero scale leaves
// no rotation to divide out: the nearest rotation then (orthonormalize), so every output stays finite.
Mat3 basis_rotation(const Mat3& A, Vec3* scale = nullptr);

// Bases read where they lie, not copied: bone j of frame f is the row-major 4x4 matrix at
// rows + 16 * (f * stride + bones[j]), as in a C-ordered (frames, stride, 4, 4) array with `bones`
// picked from it. What a bake hands over is megabytes; a copy of it costs more than the work. The
// caller vouches for it: frames >= 1, every bone index in [0, stride), every matrix finite (the
// bindings check each before the first read).
struct BasisRows {
  const double* rows = nullptr;
  int frames = 0;
  int stride = 0;
  std::vector<int> bones;
  int count() const { return static_cast<int>(bones.size()); }
  Mat3 linear(int f, int j) const {  // the 3x3 part
    return Eigen::Map<const RowMat4>(rows + 16 * (static_cast<size_t>(f) * stride + bones[j])).topLeftCorner<3, 3>();
  }
};

// frames x bones x channel_count(mode) values into `out`, each bone continuous from `previous`
// (bones x C, its current values; empty: from its first frame; not used for axis-angle, whose angle
// lies in [0, 2 pi)). Euler angles are Blender's x, y, z for the order (its first letter applied first).
void rotation_channels(const BasisRows& basis, RotationMode mode, const std::vector<double>& previous, double* out);
// frames x bones x 3 signed scales (see basis_rotation) into `out`.
void basis_scales(const BasisRows& basis, double* out);
// (frames - 1) x bones into `out`: the angle (radians, [0, pi]) each bone's rotation turns from one frame
// to the next.
void frame_turns(const BasisRows& basis, double* out);

}  // namespace pinvik
