# SPDX-License-Identifier: GPL-3.0-or-later
"""IK constraints that act on some frames only: which of a bake's targets Blender would solve on each frame.

Rigify puts two IK constraints on each limb's tip (with and without a pole) and a driver mutes one of
them; an animated switch flips them during a shot. A bake from the constraints reads, on every frame it
samples, whether each one acts, and solves only those that do. While sampling, the constraints being
replaced must not act at all, yet their drivers must still run: a constraint whose mute is driven is
silenced by an influence of 0 instead (Blender's IK skips a constraint with no influence).

Blender solves one IK constraint per bone: when two on the same bone act, only the first in its stack
counts (measured: both on equals the first alone), and so here.
"""
from dataclasses import dataclass

import numpy as np

from .dependencies import acts, switches
from .errors import PinvikError

_MUTE = {"mute", "enabled"}


@dataclass
class _Replaced:
    """One replaced IK constraint: its values before the bake and what drivers or keys set of it."""
    bone: str
    con: object
    mute: bool
    influence: float
    switched: set


class Switching:
    """What acts, per frame, among the IK constraints `replaced` [(pose bone, constraint)] that the bake's
    targets stand in for (targets[i].constraint names the one of target i, if any)."""

    def __init__(self, obj, targets, replaced):
        self.obj = obj
        self.bones = [t.bone for t in targets]
        switched = switches(obj)
        self.replaced = [_Replaced(pb.name, con, con.mute, con.influence, switched.get((pb.name, con.name), set()))
                         for pb, con in replaced]
        for r in self.replaced:
            if "influence" in r.switched and r.switched & _MUTE:
                raise PinvikError(f"Bone '{r.bone}' of '{obj.name}': drivers or keys set both the mute and the "
                                  f"influence of its IK constraint '{r.con.name}'; PinvIK can follow one switch, not both")
        by_name = {(r.bone, r.con.name): r for r in self.replaced}
        self.of = [by_name.get((t.bone, getattr(t, "constraint", ""))) for t in targets]  # per target, or None
        # A constraint nothing switches gates nothing: its target acts on every frame (a target list item
        # read from a constraint muted since still solves), at the constraint's influence.
        self.fixed = [1.0 if r is None or r.switched else (float(r.con.influence) if acts(r.con) else 1.0)
                      for r in self.of]
        # Those Blender itself solves on some frame (switched, or acting now): only they yield to each other,
        # the later in a bone's stack to the earlier.
        self.live = [r is not None and (bool(r.switched) or acts(r.con)) for r in self.of]
        self.order = [list(obj.pose.bones[r.bone].constraints).index(r.con) if r is not None else 0 for r in self.of]

    @property
    def any(self):
        """Whether drivers or keys switch any of them (then the bake reads them on every frame)."""
        return any(r is not None and r.switched for r in self.of)

    def silence(self):
        """Makes the replaced constraints act on no frame while their drivers and keys still run."""
        for r in self.replaced:
            r.con.mute = True
            if r.switched & _MUTE:  # the driver would unmute it: no influence instead
                r.con.influence = 0.0

    def restore(self):
        for r in self.replaced:
            r.con.mute, r.con.influence = r.mute, r.influence

    def probe(self, depsgraph):
        """Per target, on the frame just set: its constraint's influence if it acts, else 0, as its drivers
        and keys left it (read from the evaluated armature; what silence() set stands for the rest)."""
        pose = self.obj.evaluated_get(depsgraph).pose.bones
        out = []
        for r, fixed in zip(self.of, self.fixed):
            if r is None or not r.switched:
                out.append(fixed)
                continue
            live = pose[r.bone].constraints[r.con.name]
            mute = live.mute if r.switched & _MUTE else r.mute
            influence = live.influence if "influence" in r.switched else r.influence
            out.append(0.0 if mute or not r.con.is_valid else float(influence))
        return out

    def now(self):
        """The probe's row for the current frame, read before anything is silenced."""
        return [fixed if r is None or not r.switched else (float(r.con.influence) if acts(r.con) else 0.0)
                for r, fixed in zip(self.of, self.fixed)]

    def active(self, frames, influence):
        """(F, k) bool from the probed influences (F, k): what acts, one constraint per bone. A partial
        influence (Blender blends its IK with the pose beneath) is refused by constraint and frame."""
        influence = np.asarray(influence, dtype=np.float64).reshape(len(frames), -1)
        partial = np.argwhere((influence > 0.0) & (influence < 1.0))
        if len(partial):
            f, i = partial[0]
            raise PinvikError(f"Bone '{self.bones[i]}' of '{self.obj.name}': its IK constraint "
                              f"'{self.of[i].con.name}' has influence {influence[f, i]:g} at frame "
                              f"{frames[f]:g}; Blender blends a partial IK with the pose beneath, which PinvIK "
                              "does not model: set the influence to 0 or 1")
        on = influence > 0.0
        for i in range(len(self.bones)):
            for j in range(len(self.bones)):
                if j != i and self.bones[j] == self.bones[i] and self.live[i] and self.live[j] \
                        and self.order[j] < self.order[i]:
                    on[:, i] &= ~on[:, j]
        return on
