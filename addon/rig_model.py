# SPDX-License-Identifier: GPL-3.0-or-later
"""An armature as plain arrays, and the native skeleton built from them (no bpy here)."""
import re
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
    # Bones that inherit otherwise than fully: name -> (use_inherit_rotation, inherit_scale,
    # use_local_location), composed by the native FK as Blender does.
    inherit: dict = field(default_factory=dict)
    source: list = None  # for a subset: each bone's index in the armature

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

    def chain_bones(self, target):
        """The bones a target moves, effector first, up to what its chain count reaches."""
        path = self.ancestors(target.bone)
        return path[:min(len(path), target.chain or len(path))]

    def subset(self, bones):
        """The Rig of `bones` and all their ancestors, in the same order. A bone's pose depends only on
        its ancestors, so solving the subset gives the same numbers as solving the whole rig, for a
        fraction of the work and memory (a limb of a 159-bone metarig keeps 7 bones)."""
        keep = sorted({a for b in bones for a in self.ancestors(int(b))})
        where = np.full(len(self.names), -1, dtype=np.int64)
        where[keep] = np.arange(len(keep))
        parents = self.parents[keep]
        return Rig(names=[self.names[i] for i in keep], parents=np.where(parents >= 0, where[parents], -1),
                   rest=self.rest[keep], lengths=self.lengths[keep], basis=self.basis[keep],
                   ik={k: v[keep] for k, v in self.ik.items()}, inherit=self.inherit, source=keep)


def basis_from_pose(rig, pose, bones, skel=None):
    """(F, len(bones), 4, 4) matrix_basis that makes FK give `pose` (F, n, 4, 4) PoseBone.matrix for
    `bones`, given the poses of their parents, each bone as it inherits: whatever moved them in Blender
    (keys, drivers, constraints) becomes a basis the solver can hold still. PinvikError when a frame
    is singular (a scale of 0 above a bone)."""
    skel = _bare_skeleton(rig) if skel is None else skel
    try:
        return skel.basis_from_pose(np.asarray(pose, dtype=np.float64), [int(b) for b in bones])
    except ValueError as exc:
        raise PinvikError(named(rig, str(exc))) from None


def poses_of(rig, basis):
    """(F, n, 4, 4) PoseBone.matrix of every bone from (F, n, 4, 4) matrix_basis, as Blender composes them."""
    return _bare_skeleton(rig).fk(np.asarray(basis, dtype=np.float64))


def named(rig, message):
    """A native message with its "bone N" written as the bone's name."""
    return re.sub(r"\bbone (\d+)", lambda m: f"bone '{rig.names[int(m.group(1))]}'"
                  if int(m.group(1)) < len(rig.names) else m.group(0), message)


def _bare_skeleton(rig):
    """pinvik_core.Skeleton of the bones and how each inherits (no IK settings)."""
    skel = native.require().Skeleton(rig.parents, rig.rest, rig.lengths)
    index = {name: i for i, name in enumerate(rig.names)}
    for name, (rotation, scale, local) in rig.inherit.items():
        if name in index:  # a subset's dict still names the whole armature's bones
            skel.set_inheritance(index[name], inherit_rotation=rotation, inherit_scale=scale, local_location=local)
    return skel


def build_skeleton(rig):
    """pinvik_core.Skeleton with every bone's inheritance and every pose bone's IK settings applied."""
    skel = _bare_skeleton(rig)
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
