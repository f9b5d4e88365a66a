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

// The rotation of a basis: its columns divided by their lengths, all negated on a negative determinant
// (Blender negates all three sizes); `scale` gets those signed lengths. A zero scale leaves no
// rotation to divide out: the nearest rotation then (orthonormalize), so every output stays finite.
Mat3 basis_rotation(const Mat4& basis, Vec3* scale = nullptr);

// basis: frames x bones matrices, frame-major. Returns frames x bones x channel_count(mode) values,
// each bone continuous from `previous` (bones x C, its current values; empty: from its first frame;
// not used for axis-angle, whose angle lies in [0, 2 pi)). Euler angles are Blender's x, y, z for the
// order (its first letter applied first).
std::vector<double> rotation_channels(const Mat4List& basis, int frames, RotationMode mode,
                                      const std::vector<double>& previous = {});
// frames x bones x 3 signed scales (see basis_rotation).
std::vector<double> basis_scales(const Mat4List& basis);
// (frames - 1) x bones: the angle (radians, [0, pi]) each bone's rotation turns from one frame to the next.
std::vector<double> frame_turns(const Mat4List& basis, int frames);

}  // namespace pinvik
