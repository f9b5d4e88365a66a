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
import numpy as np

from .dependencies import acts, switches
from .errors import PinvikError


class Switching:
    """What acts, per frame, among the IK constraints `replaced` [(pose bone, constraint)] that the bake's
    targets stand in for (targets[i].constraint names the one of target i, if any)."""

    def __init__(self, obj, targets, replaced):
        self.obj = obj
        self.bones = [t.bone for t in targets]
        self.driven = switches(obj)  # {(bone, constraint name): driven properties}
        self.saved = [(pb.name, con, con.mute, con.influence) for pb, con in replaced]
        by_name = {(bone, con.name): con for bone, con, _, _ in self.saved}
        self.constraints = [by_name.get((t.bone, getattr(t, "constraint", ""))) for t in targets]
        for bone, con, _, _ in self.saved:
            props = self.driven.get((bone, con.name), set())
            if "influence" in props and props & {"mute", "enabled"}:
                raise PinvikError(f"Bone '{bone}' of '{obj.name}': drivers or keys set both the mute and the influence "
                                  f"of its IK constraint '{con.name}'; PinvIK can follow one switch, not both")
        # A constraint no driver or key switches gates nothing: its target acts on every frame (a target
        # list item read from a constraint muted since still solves), at the constraint's influence.
        self.fixed = [1.0 if c is None or self._props(i) else (float(c.influence) if acts(c) else 1.0)
                      for i, c in enumerate(self.constraints)]
        # Those Blender itself solves on some frame (switched, or acting now): only they yield to each other.
        self.live = [c is not None and (bool(self._props(i)) or acts(c)) for i, c in enumerate(self.constraints)]
        # Stack positions: of a bone's IK constraints that act, Blender solves the first.
        self.order = [list(obj.pose.bones[b].constraints).index(c) if c is not None else 0
                      for b, c in zip(self.bones, self.constraints)]

    def _props(self, i):
        c = self.constraints[i]
        return self.driven.get((self.bones[i], c.name), set()) if c is not None else set()

    @property
    def any(self):
        """Whether a driver or keys switch any of them (then the bake reads them on every frame)."""
        return any(self._props(i) for i in range(len(self.bones)))

    def silence(self):
        """Makes the replaced constraints act on no frame while their drivers still run."""
        for bone, con, _, _ in self.saved:
            con.mute = True
            if self.driven.get((bone, con.name), set()) & {"mute", "enabled"}:
                con.influence = 0.0

    def restore(self):
        for _, con, mute, influence in self.saved:
            con.mute, con.influence = mute, influence

    def probe(self, depsgraph):
        """Per target, on the frame just set: its constraint's influence if it acts, else 0, as its drivers
        left it (read from the evaluated armature; what silence() set stands for the undriven values)."""
        pose = self.obj.evaluated_get(depsgraph).pose.bones
        before = {id(con): (mute, influence) for _, con, mute, influence in self.saved}
        out = []
        for i, con in enumerate(self.constraints):
            props = self._props(i)
            if not props:
                out.append(self.fixed[i])
                continue
            mute, influence = before[id(con)]
            live = pose[self.bones[i]].constraints[con.name]
            mute = live.mute if props & {"mute", "enabled"} else mute
            influence = live.influence if "influence" in props else influence
            out.append(0.0 if mute or not con.is_valid else float(influence))
        return out

    def now(self):
        """The probe's row for the current frame, read before anything is silenced."""
        return [(float(c.influence) if acts(c) else 0.0) if self._props(i) else self.fixed[i]
                for i, c in enumerate(self.constraints)]

    def active(self, frames, influence):
        """(F, k) bool from the probed influences (F, k): what acts, one constraint per bone. A partial
        influence (Blender blends its IK with the pose beneath) is refused by constraint and frame."""
        influence = np.asarray(influence, dtype=np.float64).reshape(len(frames), -1)
        partial = np.argwhere((influence > 0.0) & (influence < 1.0))
        if len(partial):
            f, i = partial[0]
            raise PinvikError(f"Bone '{self.bones[i]}' of '{self.obj.name}': its IK constraint "
                              f"'{self.constraints[i].name}' has influence {influence[f, i]:g} at frame "
                              f"{frames[f]:g}; Blender blends a partial IK with the pose beneath, which PinvIK "
                              "does not model: set the influence to 0 or 1")
        on = influence > 0.0
        for i in range(len(self.bones)):  # a later constraint on the same bone yields to an earlier one
            for j in range(len(self.bones)):
                if j != i and self.bones[j] == self.bones[i] and self.live[i] and self.live[j] \
                        and self.order[j] < self.order[i]:
                    on[:, i] &= ~on[:, j]
        return on
