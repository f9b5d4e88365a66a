# SPDX-License-Identifier: GPL-3.0-or-later
"""Writes solved bases into pose bones, each in its own rotation mode, continuous with its current value."""
from mathutils import Matrix, Quaternion


def write_rotation(pose_bone, basis):
    """Sets the rotation (and scale, which stretch may change) of `basis`; location stays the user's."""
    _, q, scale = Matrix(basis.tolist()).decompose()
    mode = pose_bone.rotation_mode
    if mode == 'QUATERNION':
        q.make_compatible(pose_bone.rotation_quaternion)  # no sign flip against the current value
        pose_bone.rotation_quaternion = q
    elif mode == 'AXIS_ANGLE':
        angle, *axis = pose_bone.rotation_axis_angle
        q.make_compatible(Quaternion(axis, angle))
        axis, angle = q.to_axis_angle()
        pose_bone.rotation_axis_angle = (angle, *axis)
    else:  # an Euler order: the angles nearest the current ones, no 2 pi jumps
        pose_bone.rotation_euler = q.to_matrix().to_euler(mode, pose_bone.rotation_euler)
    if (scale - pose_bone.scale).length > 1e-6:
        pose_bone.scale = scale


def rotation_values(pose_bone):
    """The bone's rotation channel values in its mode, as keyed."""
    mode = pose_bone.rotation_mode
    if mode == 'QUATERNION':
        return list(pose_bone.rotation_quaternion)
    if mode == 'AXIS_ANGLE':
        return list(pose_bone.rotation_axis_angle)
    return list(pose_bone.rotation_euler)


class RotationWriter:
    """Writes bases into the same pose bones again and again (a drag's mouse moves): each rotation
    mode's values for all its bones in one native call (pinvik_core.rotation_channels), continuous with
    the values this wrote before, as write_rotation is with the current ones. Scale is not written."""

    def __init__(self, pose_bones, rows, held=None):
        """`pose_bones`: the bones; `rows`: each one's row in the bases write() is given; `held`: {row:
        (mask, values)} channels written as `values` wherever `mask` is set, whatever the basis says
        (a drag's locked Euler axes)."""
        import numpy as np
        self._np = np
        self.held = held or {}
        self.groups = {}
        for pb, row in zip(pose_bones, rows):
            mode = pb.rotation_mode
            prop = {'QUATERNION': "rotation_quaternion", 'AXIS_ANGLE': "rotation_axis_angle"}.get(mode, "rotation_euler")
            bones, at, _ = self.groups.setdefault(mode, ([], [], prop))
            bones.append(pb)
            at.append(int(row))
        self.read()

    def read(self):
        """Takes the bones' current values as the ones to stay continuous with."""
        self.values = {mode: self._np.array([tuple(getattr(pb, prop)) for pb in bones], dtype=self._np.float64)
                       for mode, (bones, _, prop) in self.groups.items()}

    def write(self, basis, rows):
        """Writes the bones whose row is in `rows` (a set) from `basis` (n, 4, 4)."""
        from .native import require
        pk = require()
        for mode, (bones, at, prop) in self.groups.items():
            if not rows.intersection(at):
                continue
            values = pk.rotation_channels(basis[None], at, mode, self.values[mode])[0]
            for k, (pb, row) in enumerate(zip(bones, at)):
                if row in rows:
                    if row in self.held:
                        mask, kept = self.held[row]
                        values[k][mask] = kept[mask]
                    setattr(pb, prop, values[k])
                    self.values[mode][k] = values[k]

    def snapshot(self):
        """The values last written, to go back to with restore()."""
        return {mode: v.copy() for mode, v in self.values.items()}

    def restore(self, snapshot, rows):
        """Writes the bones whose row is in `rows` back to their values in `snapshot`."""
        for mode, (bones, at, prop) in self.groups.items():
            for k, (pb, row) in enumerate(zip(bones, at)):
                if row in rows:
                    setattr(pb, prop, snapshot[mode][k])
                    self.values[mode][k] = snapshot[mode][k]

    def values_of(self, row):
        """The channel values last written to (or read from) the bone of `row`."""
        for mode, (bones, at, _) in self.groups.items():
            if row in at:
                return self.values[mode][at.index(row)]
        raise KeyError(row)
