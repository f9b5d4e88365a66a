# SPDX-License-Identifier: GPL-3.0-or-later
"""A drag: one bone's tail (or head) pulled to a point while every pin holds, posed as plain FK.

The drag operator's mouse moves and pinvik.api.drag share this. A DragSession reads the rig once;
each step solves from the pose the step before left (so the pose moves on continuously) and writes
only the bones that turned; cancel puts every channel it wrote back as it was, bit for bit; confirm
keys the bones that moved, in their own rotation modes, when auto-keying is on. The rest objective
pulls, within what the goals leave free, towards the pose the drag started from, so the bones the
drag does not need stay near where they were (the Pose Preference is that pull's gain per iteration:
how fast they go back while the mouse moves); a bone counts by how much of the rig it carries and how
far it is from the dragged bone, so the limb does the reaching and the spine turns only as far as it
must. Pins come before the dragged bone: when the point is out of reach, the pins still hold and the
bone gets as near as they let it.
"""
import weakref
from dataclasses import dataclass, field

import bpy
import numpy as np

from . import dependencies, goals, keyframes, native, pins, pose_write, rotation_keys
from .api import held_pose, options_from_settings
from .drag_chains import drag_chains
from .errors import PinvikError, require_bool
from .rig_model import AXES, build_skeleton, named
from .rig_read import check_armature, read_array, read_rig

EULER = {'XYZ', 'XZY', 'YXZ', 'YZX', 'ZXY', 'ZYX'}
# The costliest bone moves at most this many times slower than the cheapest: beyond that the steps
# crawl wherever the cheap bones cannot reach alone (a hand pulled out of the arm's reach).
MOST_WEIGHT = 10.0
RIGID = "rigid"  # see _lock_plan
_sessions = weakref.WeakSet()  # the drags under way (between DragSession() and confirm or cancel)
# Rounds of solve and lock a step may take when Euler bones in the chains have some axes locked.
LOCK_ROUNDS = 8


@dataclass
class DragReport:
    bone: str                   # the dragged bone
    residual: float             # its tail (or head) to the point, armature units
    pins: dict                  # pinned bone -> residual of its tail, armature units
    pin_rotations: dict         # pinned bone holding its rotation -> radians
    converged: bool             # the point reached and every pin held, within the tolerance
    iterations: int
    chain: list = field(default_factory=list)  # the bones the dragged chain may turn, the lowest first
    bones: list = field(default_factory=list)  # the bones this drag has turned so far
    changed: int = 0            # the bones this step wrote (0: the pose has settled for this point)


def _lock_plan(pb, locked):
    """How a drag keeps the rotation channels `locked` (PoseBone.lock_rotation) of `pb`: None (nothing
    locked), RIGID (it does not turn), or the mask of its Euler channels to keep, which are also the IK
    axes it solves with locked.
    An Euler bone free about one axis turns about it (its IK axes locked but that one: exact when the
    locked angles are 0, else near it, see DragSession.step); one with the axis applied first locked at 0
    and Y in the middle (XYZ, ZYX) turns exactly as swing about the last and twist. Every other lock
    (all axes, one Euler axis otherwise, any on a quaternion or axis-angle bone, whose locks Blender
    applies to Euler angles or single components) no turn keeps in general: the bone stays rigid."""
    locked = np.asarray(locked, dtype=bool)
    four_d = pb.lock_rotations_4d and pb.lock_rotation_w
    if pb.rotation_mode not in EULER:
        return RIGID if locked.any() or four_d else None
    if not locked.any():
        return None
    if locked.sum() == 2:
        return locked
    first = "XYZ".index(pb.rotation_mode[0])
    if locked.sum() == 1 and locked[first] and pb.rotation_mode[1] == 'Y' and pb.rotation_euler[first] == 0.0:
        return locked
    return RIGID


def blocked_bones(obj, rig, bones, plans):
    """({bone index: why}, {bone index}) for `bones`: those PinvIK may not turn, as a constraint or driver
    acts on them (see dependencies.overridden), and those a chain passes through rigidly: a turn would
    change a locked rotation channel of theirs (every axis locked, as on Rigify's mechanism bones, or one
    a turn cannot keep: see _lock_plan), and what acts on them, if anything, is a Copy
    Scale, which a drag that turns bones and keeps their scales leaves as it is. A rigid bone keeps the
    basis that gives Blender's evaluated pose. `plans`: {bone index: _lock_plan} of `bones`."""
    out, rigid = {}, set()
    scale_only = {}
    for name, why, what in dependencies.overridden(obj, [rig.names[b] for b in bones]):
        b = rig.names.index(name)
        if what == 'COPY_SCALE':
            scale_only.setdefault(b, why)
        else:
            out.setdefault(b, why)
    for b in bones:
        if b in out:
            continue
        if plans[b] is RIGID:
            rigid.add(b)
        elif b in scale_only:
            out[b] = scale_only[b]
    return out, rigid


def _with_transform_locks(rig, plans, bones, rigid):
    """rig.ik with the IK locks the `plans` (_lock_plan) give `bones` for their transform locks added,
    and the `rigid` bones locked on every axis."""
    ik = {k: v.copy() for k, v in rig.ik.items()}
    for b in bones:
        plan = plans[b]
        solve_locks = np.ones(3, bool) if b in rigid else np.zeros(3, bool) if plan is None else plan
        for a, locked in zip(AXES, solve_locks):
            ik[f"lock_ik_{a}"][b] |= bool(locked)
    return ik


def dragging(obj):
    """Whether a drag of the armature object `obj` is under way (live goals leave it alone meanwhile)."""
    return any(s.obj == obj for s in list(_sessions))


class DragSession:
    """One drag of `bone` of the armature object; PinvikError (naming what is wrong) before any write."""

    def __init__(self, obj, bone, use_tail=True, chain=0, insert_keyframes=None, context=None):
        context = context or bpy.context
        check_armature(obj)
        pk = native.require()
        self.obj = obj
        rig = read_rig(obj)
        if not isinstance(bone, str) or bone not in rig.names:
            raise PinvikError(f"Armature '{obj.name}' has no bone {bone!r} to drag")
        b = rig.names.index(bone)
        require_bool("use_tail", use_tail)
        if obj.data.pose_position == 'REST':
            raise PinvikError(f"Armature '{obj.name}' shows its Rest Position, where no pose is seen; switch it "
                              "to Pose Position to drag")
        self.bone, self.use_tail = bone, bool(use_tail)
        if isinstance(chain, bool) or not isinstance(chain, (int, np.integer)) or chain < 0:
            raise PinvikError(f"chain must be a whole number of bones, 0 or more (0: as far as the drag can "
                              f"reach), not {chain!r}")
        pinned = pins.pinned(obj)
        related = set(rig.ancestors(b)).union(*(rig.ancestors(rig.names.index(p)) for p in pinned))
        locks = read_array(obj.pose.bones, "lock_rotation", len(rig.names), bool, 3)
        plans = {i: _lock_plan(obj.pose.bones[rig.names[i]], locks[i]) for i in related}
        blocked, rigid = blocked_bones(obj, rig, sorted(related), plans)
        if b in blocked:
            raise PinvikError(f"Cannot drag '{bone}': {blocked[b]}")
        try:
            chains = drag_chains(rig.parents, b, self.use_tail, int(chain), [rig.names.index(p) for p in pinned],
                                 set(blocked), rigid)
        except ValueError as exc:
            raise PinvikError(f"Cannot drag the {'tail' if self.use_tail else 'head'} of '{bone}' in "
                              f"'{obj.name}': {exc}") from None
        for p, blocker in chains.unheld.items():
            raise PinvikError(f"Pin '{rig.names[p]}' cannot be held while '{bone}' is dragged: "
                              f"{blocked[blocker]}, and it lies between the pin and the dragged chain")
        self.chains, self.longest = chains, chains.longest
        # Bones in the chains: the dragged chain, the pins' chains, and the dragged bone itself when its
        # head is dragged and it is pinned (its tail stays by turning it); all but the rigid ones turn.
        turning = sorted(set(chains.dragged).union(*chains.pins.values()) | {b})
        self.rigid = sorted(rigid.intersection(turning))
        moving = {rig.names[i] for i in turning}
        drivers = dependencies.driver_index(obj.animation_data)
        for p in pinned:  # a pin off the chains stays only if nothing ties it to them
            if rig.names.index(p) not in chains.pins and p != bone:
                hit = dependencies.follows(obj, p, moving, turn_only=True, drivers=drivers)
                if hit:
                    raise PinvikError(f"Pin '{p}' cannot be held while '{bone}' is dragged: a constraint or driver "
                                      f"makes it follow '{hit}', which the drag turns")
        if insert_keyframes is not None:
            require_bool("insert_keyframes", insert_keyframes)
        self.key = (bpy.context.scene.tool_settings.use_keyframe_insert_auto if insert_keyframes is None
                    else bool(insert_keyframes))
        pose_bones = obj.pose.bones
        if self.key:  # refusals first: nothing is written when the keys cannot be
            keyframes.check_writable(obj, [c for i in turning for c in keyframes.rotation_channels(
                rig.names[i], pose_bones[i].rotation_mode)])

        depsgraph = context.evaluated_depsgraph_get()
        world = np.array(obj.matrix_world, dtype=np.float64)  # as evaluated (a scale just set)
        if not abs(np.linalg.det(world[:3, :3])) > 1e-12:
            raise PinvikError(f"Armature '{obj.name}' has a singular object transform (a zero scale?); no point "
                              "can be dragged to")
        start = held_pose(depsgraph, obj, rig, [i for i in turning if i not in rigid], rigid.intersection(turning))
        rig.ik = _with_transform_locks(rig, plans, turning, self.rigid)
        pull = _weigh_by_cost(rig.ik, _cost(rig, b, turning, rigid), turning)
        sub = rig.subset(turning)
        sub.basis = start[sub.source]
        where = {full: i for i, full in enumerate(sub.source)}
        self.rig, self.where = sub, where
        try:
            self.skeleton = build_skeleton(sub)
        except PinvikError as exc:
            raise PinvikError(f"Armature '{obj.name}': {exc}") from None
        self.start = sub.basis.copy()
        self.current = self.start.copy()

        settings = obj.pinvik
        opt = options_from_settings(settings)
        # Solved to half the tolerance: the pins then stay inside it however many moves a drag makes, also
        # as Blender shows them in single precision. Reported against the tolerance itself.
        self.tolerance = opt.tolerance
        self._options = dict(method='dls' if opt.method == 'analytic' else opt.method, tolerance=opt.tolerance / 2,
                             rotation_tolerance=opt.rotation_tolerance / 2, damping=opt.damping,
                             rest_weight=settings.drag_preference, preferred=self.start,
                             beta=pull[sub.source], restarts=0, use_stretch=False)
        self.iterations = opt.max_iterations
        self._by_budget = {}
        pose = self.skeleton.fk(self.start)
        self.pin_targets, self.pin_names = [], []
        for p, pin_chain in chains.pins.items():
            i = where[p]
            tail = pose[i] @ np.array([0.0, sub.lengths[i], 0.0, 1.0])
            rotation = goals.rotation_of(pose[i]) if pinned[rig.names[p]] else None
            self.pin_targets.append(pk.Target(i, tail[:3], rotation=rotation, chain=len(pin_chain), priority=1))
            self.pin_names.append(rig.names[p])
        self.still = [p for p in pinned if rig.names.index(p) not in chains.pins and p != bone]
        self.chain_count = len(chains.dragged) + (0 if self.use_tail else 1)
        self.effector = where[b]
        self.to_armature = np.linalg.inv(world)
        self.turning = [where[i] for i in turning]
        self.saved = {i: saved_channels(pose_bones[rig.names[i]]) for i in turning}
        # Euler bones with some axes locked: the solve turns them about the free ones as near as its
        # swing-twist axes allow; the locked channels are then written back as they were and the pose
        # taken from the channels written, so a lock holds bit for bit and the report tells the truth.
        held = {where[i]: (plans[i], np.array(pose_bones[rig.names[i]].rotation_euler, dtype=np.float64))
                for i in turning if i not in rigid and plans[i] is not None and plans[i] is not RIGID}
        self.held_modes = {where[i]: pose_bones[rig.names[i]].rotation_mode for i in turning if where[i] in held}
        rows = sorted(self.held_modes)  # a drag turns, never scales: their scales as at the start
        self.held_scales = dict(zip(rows, pk.basis_scales(self.start[None], rows)[0])) if rows else {}
        self.writer = pose_write.RotationWriter([pose_bones[rig.names[i]] for i in turning], self.turning, held)
        self.moved = set()
        i = self.effector
        point = pose[i] @ np.array([0.0, sub.lengths[i] if self.use_tail else 0.0, 0.0, 1.0])
        self.grabbed = (world @ point)[:3]  # world space, at the start
        _sessions.add(self)

    @property
    def chain(self):
        """The names of the bones the dragged chain may turn, the lowest first."""
        return [self.rig.names[self.where[i]] for i in self.chains.dragged]

    def options(self, max_iterations=None):
        """pinvik_core.Options of this drag's solves, with at most `max_iterations` (default: the
        armature's setting) for each of its stages."""
        its = self.iterations if max_iterations is None else max(1, int(max_iterations))
        if its not in self._by_budget:
            self._by_budget[its] = native.require().Options(max_iterations=its, **self._options)
        return self._by_budget[its]

    def step(self, position, max_iterations=None):
        """Solves for the dragged point at `position` (world space) with every pin held and writes the
        bones that turned; returns a DragReport. `max_iterations` bounds each stage of the solve (the
        pins, the dragged bone, the pull towards the pose the drag started from); the operator's mouse
        moves use a few, since the next move goes on from where this one stopped."""
        try:
            point = np.asarray(position, dtype=np.float64)
        except (TypeError, ValueError):
            point = None
        if point is None or point.shape != (3,) or not np.isfinite(point).all():
            raise PinvikError(f"position must be three finite numbers (world space), got {position!r}")
        pk = native.require()
        local = self.to_armature @ np.append(point, 1.0)
        dragged = pk.Target(self.effector, local[:3], chain=self.chain_count, use_tail=self.use_tail)
        targets = [dragged] + self.pin_targets
        rows, iterations, best = set(), 0, None
        # With locked Euler axes each round's solve turns the bones as near as it can, the locks then put
        # back; a few rounds from the pose the last one left may bring the point nearer (LOCK_ROUNDS at
        # most, while they gain); the best round's pose is the one kept.
        for _ in range(1 + (LOCK_ROUNDS if self.held_modes else 0)):
            try:
                result = pk.solve(self.skeleton, self.current, targets, self.options(max_iterations))
            except ValueError as exc:
                raise PinvikError(f"Armature '{self.obj.name}': {named(self.rig, str(exc))}") from None
            iterations += int(result.iterations)
            before, self.current = self.current, np.array(result.basis)  # the pose bones hold `before`
            turning = np.asarray(self.turning)
            now = set(turning[np.any(self.current[turning] != before[turning], axis=(1, 2))].tolist())
            residuals, rotation_residuals = list(result.residuals), list(result.rotation_residuals)
            if now:
                self.writer.write(self.current, now)
                locked = now.intersection(self.held_modes)
                for i in locked:  # the pose of the channels written, the locked ones as they were
                    values = self.writer.values_of(i)
                    self.current[i, :3, :3] = rotation_keys.matrices(values[None], self.held_modes[i])[0] \
                        @ np.diag(self.held_scales[i])
                if locked:
                    residuals, rotation_residuals = self._residuals(targets)
            rows |= now
            miss = sum(residuals) + sum(rotation_residuals)
            if best is not None and miss >= best[0]:  # no gain: back to the best round's pose
                _, self.current, snapshot, residuals, rotation_residuals = best
                self.writer.restore(snapshot, rows)
                break
            if not self.held_modes or not now or \
                    (max(residuals) <= self.tolerance and max(rotation_residuals) <= self.tolerance):
                break
            best = (miss - 1e-9 * (1.0 + miss), self.current.copy(), self.writer.snapshot(), residuals,
                    rotation_residuals)
        for full, i in zip(self.saved, self.turning):
            if i in rows:
                self.moved.add(full)
        changed = len(rows)
        names = self.pin_names
        return DragReport(
            bone=self.bone, residual=float(residuals[0]),
            pins={**{n: float(r) for n, r in zip(names, residuals[1:])}, **{n: 0.0 for n in self.still}},
            pin_rotations={n: float(r) for n, r, t in zip(names, rotation_residuals[1:], self.pin_targets)
                           if t.rotation is not None},
            converged=bool(max(residuals) <= self.tolerance and max(rotation_residuals) <= self.tolerance),
            iterations=iterations, chain=self.chain,
            bones=[self.rig.names[self.where[i]] for i in sorted(self.moved)], changed=changed)

    def _residuals(self, targets):
        """(positions, rotations) of how far `targets` are from their goals in the current pose."""
        pose = self.skeleton.fk(self.current)
        out, turns = [], []
        for t in targets:
            point = pose[t.bone] @ np.array([0.0, self.rig.lengths[t.bone] if t.use_tail else 0.0, 0.0, 1.0])
            out.append(float(np.linalg.norm(point[:3] - np.asarray(t.position))))
            if t.rotation is None:
                turns.append(0.0)
            else:
                R = goals.rotation_of(pose[t.bone]).T @ np.asarray(t.rotation)
                turns.append(float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))
        return out, turns

    def cancel(self):
        """Every channel the drag wrote as it was before, bit for bit."""
        pose_bones = self.obj.pose.bones
        for full in sorted(self.moved):
            restore_channels(pose_bones[self.rig.names[self.where[full]]], self.saved[full])
        self.moved.clear()
        self.current = self.start.copy()
        self.writer.read()
        _sessions.discard(self)

    def confirm(self):
        """Keys the bones that moved when auto-keying (or insert_keyframes) asked for it; returns their names."""
        _sessions.discard(self)
        names = [self.rig.names[self.where[i]] for i in sorted(self.moved)]
        if self.key and names:
            keyframes.key_rotations_now(self.obj, [self.obj.pose.bones[n] for n in names])
        return names


def _cost(rig, dragged, bones, rigid=()):
    """(n,) how much turning each of `bones` costs (others 1): the length of bone it carries (itself
    and everything below it: turning the spine moves the whole body, turning a forearm only the hand)
    times (1 + its distance in bones from the dragged bone)^2, so what is near the dragged bone moves
    first and a pinned limb far from it is left alone; the dragged bone costs what the next bone above
    it that turns (not `rigid`) does: a hand dragged by its tail moves with the arm rather than spinning
    on its own. Measured on the metarig, a wrist dragged 13 cm
    with both feet and the other hand pinned: the dragged arm turns up to 0.65 rad, the pinned arm
    0.06 and the spine 0.016 (by carried length alone: 0.34, 0.27 and 0.05)."""
    carried = np.asarray(rig.lengths, dtype=np.float64).copy()
    for b in range(len(carried) - 1, -1, -1):  # parents come before children
        if rig.parents[b] >= 0:
            carried[rig.parents[b]] += carried[b]
    up = {a: i for i, a in enumerate(rig.ancestors(dragged))}
    cost = np.ones(len(carried))
    for b in bones:
        path = rig.ancestors(b)
        hops = next(i + up[a] for i, a in enumerate(path) if a in up) if set(path) & up.keys() else len(path)
        cost[b] = max(carried[b], 1e-9) * (1 + hops) ** 2
    above = next((a for a in rig.ancestors(dragged)[1:] if a in bones and a not in rigid), None)
    if dragged in bones and above is not None:  # grabbed by it, it goes with its limb: not the cheapest
        cost[dragged] = cost[above]
    return cost


def _weigh_by_cost(ik, cost, bones):
    """(n, 3) weights of the pull towards the start pose, and each bone's IK stiffness raised to match:
    a bone counts by its cost (_cost) relative to the cheapest of `bones`. The steps then measure a
    motion as the pull does (a bone's axes move with weight w, w^2 = cheapest / cost, at least
    1 / MOST_WEIGHT^2, so the spine turns little from the first step on), and the pull, weighed 1 / w^2,
    brings every bone back at one rate."""
    light = cost[bones].min()
    ratio = np.maximum(light / cost, MOST_WEIGHT ** -2)
    for a in AXES:
        key = f"ik_stiffness_{a}"
        free = 1.0 - ik[key][bones]
        ik[key][bones] = 1.0 - free * np.sqrt(ratio[bones])
    return np.repeat((1.0 / ratio)[:, None], 3, axis=1)


def saved_channels(pb):
    """A pose bone's rotation mode, rotation channels and scale, as stored."""
    return (pb.rotation_mode, tuple(pb.rotation_quaternion), tuple(pb.rotation_euler),
            tuple(pb.rotation_axis_angle), tuple(pb.scale))


def restore_channels(pb, saved):
    """Puts back what saved_channels read, bit for bit."""
    mode, quaternion, euler, axis_angle, scale = saved
    pb.rotation_quaternion, pb.rotation_euler, pb.rotation_axis_angle = quaternion, euler, axis_angle
    pb.rotation_mode = mode
    pb.scale = scale


def drag(obj, bone, position, use_tail=True, chain=0, insert_keyframes=None):
    """A drag of one step (see pinvik.api.drag)."""
    session = DragSession(obj, bone, use_tail=use_tail, chain=chain, insert_keyframes=insert_keyframes)
    try:
        report = session.step(position)
    except PinvikError:
        session.cancel()
        raise
    session.confirm()
    return report

