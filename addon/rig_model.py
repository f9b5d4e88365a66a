# SPDX-License-Identifier: GPL-3.0-or-later
"""An armature as plain arrays, and the native skeleton built from them (no bpy here)."""
from dataclasses import dataclass, field

import numpy as np

from . import native
from .errors import PinvikError

AXES = "xyz"


@dataclass
class Rig:
    """What the solver needs of an armature, in Blender's bone order (parents before children)."""
    names: list
    parents: np.ndarray         # int (n,)
    rest: np.ndarray            # (n, 4, 4) Bone.matrix_local
    lengths: np.ndarray         # (n,) Bone.length
    basis: np.ndarray           # (n, 4, 4) PoseBone.matrix_basis
    ik: dict = field(default_factory=dict)  # name -> (n, ...) arrays of the pose bones' IK settings
    # Bones whose inheritance FK does not model: name -> reason.
    unsupported: dict = field(default_factory=dict)

    def index(self, bone_name, what="bone"):
        try:
            return self.names.index(bone_name)
        except ValueError:
            raise PinvikError(f"{what} '{bone_name}' is not a bone of this armature") from None

    def ancestors(self, bone):
        """The bone and every parent up to the root."""
        out = []
        while bone >= 0:
            out.append(bone)
            bone = int(self.parents[bone])
        return out


def check_inheritance(rig, bones):
    """Refuses, naming the bone, when a bone the targets depend on inherits in a way FK ignores."""
    for b in sorted(set(bones)):
        reason = rig.unsupported.get(rig.names[b])
        if reason:
            raise PinvikError(f"Bone '{rig.names[b]}' {reason}; PinvIK solves bones with full inheritance only")


def build_skeleton(rig):
    """pinvik_core.Skeleton with every pose bone's IK settings applied."""
    pk = native.require()
    skel = pk.Skeleton(rig.parents, rig.rest, rig.lengths)
    ik = rig.ik
    if not ik:
        return skel
    lock = np.stack([ik[f"lock_ik_{a}"] for a in AXES], axis=1)
    use_limit = np.stack([ik[f"use_ik_limit_{a}"] for a in AXES], axis=1)
    lo = np.stack([ik[f"ik_min_{a}"] for a in AXES], axis=1)
    hi = np.stack([ik[f"ik_max_{a}"] for a in AXES], axis=1)
    stiff = np.stack([ik[f"ik_stiffness_{a}"] for a in AXES], axis=1)
    stretch = ik["ik_stretch"]
    # Only bones that differ from the defaults need a call.
    custom = lock.any(1) | use_limit.any(1) | (stiff != 0).any(1) | (stretch != 0)
    for b in np.flatnonzero(custom):
        try:
            skel.set_ik(int(b), lock=tuple(bool(v) for v in lock[b]), use_limit=tuple(bool(v) for v in use_limit[b]),
                        min=lo[b], max=hi[b], stiffness=np.minimum(stiff[b], 0.99), stretch=float(stretch[b]))
        except ValueError as exc:
            raise PinvikError(f"Bone '{rig.names[b]}': {exc}") from None
    return skel
