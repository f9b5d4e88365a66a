"""Blender's own IK bake against PinvIK's bake of the same IK constraints, in one Blender process.

    tools/bpy.sh 5.3 bench/bake_vs_blender.py -- [--quick]          (also 4.5, 5.0: Blender as a module)
    tools/blender.sh -b --factory-startup --python-exit-code 1 --python bench/bake_vs_blender.py -- [--quick]

The scenes are built with version-independent code (keys through pinvik.keyframes, bone selection
through pinvik.compat), so the same script runs on Blender 3.4 (legacy actions) and 4.4+ (slotted).

Every row builds a fresh scene twice from the same data (Rigify human metarig(s), goal empties keyed on
every frame, IK constraints) and bakes it once with each tool:

  Blender  bpy.ops.nla.bake(frame_start, frame_end, step=1, only_selected=True, visual_keying=True,
           clear_constraints=True, bake_types={'POSE'}), only the chain bones selected, Standard
           ('LEGACY') solver, the constraints' default 500 iterations.
  PinvIK   pinvik.api.bake([objs], start, end, source="constraints", after="mute"), all armatures in one call, with the
           armature's default PinvIK settings (DLS, 100 iterations, tolerance 1e-5).

Goals are exactly reachable: they are the effector tails of the same rig posed by smooth sinusoidal FK
rotations of the chain bones (a different phase per armature), recorded by Blender itself.
Residuals are measured the same way for both after the bake: frame_set over the baked range with the
IK constraints removed (Blender) or muted (PinvIK), distance in world space from each effector's tail
to its goal empty. "pops" counts, in the same sweep and for both tools alike, the frames where a chain
bone turns by more than 0.5 rad in the space of what its chain hangs from while its goals move less than
5% of the chain's length (pinvik.flips, the bake report's test, on the poses Blender evaluates).
Two floors are printed for PinvIK: the frame_set floor (a bare frame_set sweep of what the bake must
evaluate, the goals) and the strict floor (the goals' own F-curves evaluated, which is how the bake reads
such goals). "peak MB" is how far the process's peak RSS rose above its RSS at the start of the bake
(VmHWM is reset before each bake through /proc/self/clear_refs; falls back to ru_maxrss growth).
A bake faster than 5 s is run 3 times (fresh scene each time) and the fastest run counts, for both tools; so does
the fastest of each of PinvIK's floors, timed on every run just before its bake (a single sweep swings by a
third between minutes); the fastest floor and the fastest bake may come from different runs.
"""
import ctypes
import gc
import math
import re
import resource
import sys
import time

import bpy
import addon_utils  # noqa: E402 (bpy as a module puts it on the path)
import numpy as np

import pinvik
import pinvik_core as pk
from pinvik import compat, flips, keyframes, sampling

ARGS = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
QUICK = "--quick" in ARGS
FPS = 24.0
SPACING = 1.5  # metres between armatures along X

SKIN_SEGMENTS, SKIN_RINGS = 128, 64
SKIN_VERTS = SKIN_SEGMENTS * (SKIN_RINGS - 1) + 2

# Effector, chain_count (0 = to the root).
LIMBS = [("forearm.L", 2), ("forearm.R", 2), ("shin.L", 2), ("shin.R", 2)]
BODY = [("hand.L", 0), ("hand.R", 0), ("foot.L", 0), ("foot.R", 0), ("spine.006", 0)]
# The cat metarig: an ear chain hanging off the face that the eye's chain moves (its goal needs the face
# where the eye's solve may not put it: out of the ear chain's reach on some frames), the eye, two fingers.
ANIMAL = [("ear.L.001", 2), ("eye.L", 2), ("f_index.002.L", 2), ("f_middle.002.L", 2)]

if QUICK:
    LIMB_FRAMES, BODY_FRAMES = 50, 50
    SCALE_FRAMES, ARMATURE_COUNTS, ARMATURE_FRAMES = [20, 50, 100], [1, 2], 50
    BLENDER_MAX_FRAMES = 100
else:
    LIMB_FRAMES, BODY_FRAMES = 1000, 1000
    SCALE_FRAMES, ARMATURE_COUNTS, ARMATURE_FRAMES = [100, 500, 1000, 2000, 5000, 10000], [1, 2, 4], 1000
    # Blender's bake is quadratic in frames; at 5000 it would take minutes (estimate printed with the table).
    BLENDER_MAX_FRAMES = 2000


# ---------------------------------------------------------------------------------------------- scene

def log(msg):
    print(msg, file=sys.stderr, flush=True)


def clear_scene():
    if bpy.context.object is not None and bpy.context.object.mode != 'OBJECT':
        bpy.ops.object.mode_set(mode='OBJECT')
    for coll in (bpy.data.objects, bpy.data.armatures, bpy.data.meshes, bpy.data.cameras, bpy.data.lights,
                 bpy.data.actions):
        for item in list(coll):
            coll.remove(item)
    gc.collect()


def add_metarig(name, location, rig="human"):
    bpy.ops.object.select_all(action='DESELECT')
    getattr(bpy.ops.object, f"armature_{rig}_metarig_add")()
    obj = bpy.context.object
    obj.name = obj.data.name = name
    obj.location = location
    obj.pose.ik_solver = 'LEGACY'
    return obj


def chain_bones(obj, effectors):
    """The bones each IK constraint moves (effector and `chain_count - 1` parents; 0 = to the root)."""
    out = []
    for bone, count in effectors:
        b = obj.data.bones[bone]
        n = 0
        while b is not None and (count == 0 or n < count):
            if b.name not in out:
                out.append(b.name)
            b, n = b.parent, n + 1
    return out


def key_linear(obj, action, channels, frames, values):
    """Linear keys on (data_path, index, group) `channels`, values (F, C), in `action` assigned to obj."""
    keyframes.write_keys(obj, action, channels, frames, values, interpolation='LINEAR')


def key_fk(obj, bones, frames, phase):
    """Smooth FK motion on `bones`: sinusoidal rotation vectors about each bone's rest, knees/elbows bent."""
    t = frames / FPS
    action = keyframes.ensure_action(obj, obj.name + "_FK")
    rng = np.random.default_rng(1234)  # frequencies and phases per bone and axis; the same for every call
    channels, columns = [], []
    for name in bones:
        pb = obj.pose.bones[name]
        freq = 2 * math.pi / rng.uniform(2.0, 5.0, 3)
        ph = rng.uniform(0, 2 * math.pi, 3) + phase
        amp = np.array([0.45, 0.25, 0.35])
        if name.startswith(("spine", "shoulder")):
            amp = np.array([0.12, 0.08, 0.10])
        w = amp[None] * np.sin(freq[None] * t[:, None] + ph[None])
        if name.startswith(("forearm", "shin")):  # hinge bend about local X, kept away from straight
            w = np.zeros_like(w)
            w[:, 0] = 0.9 + 0.45 * np.sin(freq[0] * t + ph[0])
        if pb.rotation_mode == 'QUATERNION':
            angle = np.linalg.norm(w, axis=1)
            axis = w / np.maximum(angle, 1e-12)[:, None]
            columns.append(np.column_stack([np.cos(angle / 2), np.sin(angle / 2)[:, None] * axis]))
        else:  # Euler bones (shoulders): the same angles as Euler angles
            columns.append(w)
        channels += keyframes.rotation_channels(name, pb.rotation_mode)
    key_linear(obj, action, channels, frames, np.concatenate(columns, axis=1))


_GOAL_CACHE = {}


def goal_paths(effectors, n_frames, phase, rig="human"):
    """(F, k, 3) world positions of the effector tails of an FK-animated metarig at the origin, frames 1..F."""
    key = (tuple(effectors), phase, rig)
    cached = _GOAL_CACHE.get(key)
    if cached is not None and len(cached) >= n_frames:
        return cached[:n_frames]
    clear_scene()
    obj = add_metarig("fk_source", (0, 0, 0), rig)
    frames = np.arange(1, n_frames + 1, dtype=np.float64)
    key_fk(obj, chain_bones(obj, effectors), frames, phase)
    scene = bpy.context.scene
    out = np.empty((n_frames, len(effectors), 3))
    for f in range(n_frames):
        scene.frame_set(f + 1)
        mw = obj.matrix_world
        for i, (bone, _) in enumerate(effectors):
            out[f, i] = mw @ obj.pose.bones[bone].tail
    clear_scene()
    _GOAL_CACHE[key] = out
    return out


def add_skin(obj):
    """A character-like mesh on the metarig: a UV sphere stretched over the body (SKIN_VERTS vertices),
    each vertex bound to its nearest deform bone, an Armature modifier and Subdivision level 1 on top,
    so every frame deforms and subdivides it as a skinned character would."""
    bpy.ops.mesh.primitive_uv_sphere_add(segments=SKIN_SEGMENTS, ring_count=SKIN_RINGS, radius=1.0)
    skin = bpy.context.object
    skin.name = obj.name + "_skin"
    n = len(skin.data.vertices)
    co = np.empty(n * 3)
    skin.data.vertices.foreach_get("co", co)
    co = co.reshape(n, 3) * [0.45, 0.25, 0.9] + [0.0, 0.0, 0.95]
    skin.data.vertices.foreach_set("co", co.ravel())
    skin.location = obj.location
    bones = [b for b in obj.data.bones if b.use_deform]
    heads = np.array([b.head_local for b in bones], dtype=np.float64)
    tails = np.array([b.tail_local for b in bones], dtype=np.float64)
    seg = tails - heads
    t = np.clip(np.einsum("vbi,bi->vb", co[:, None] - heads[None], seg) / np.einsum("bi,bi->b", seg, seg), 0, 1)
    nearest = np.argmin(np.linalg.norm(co[:, None] - (heads[None] + t[..., None] * seg[None]), axis=2), axis=1)
    for j, b in enumerate(bones):
        idx = np.flatnonzero(nearest == j).tolist()
        if idx:
            skin.vertex_groups.new(name=b.name).add(idx, 1.0, 'REPLACE')
    skin.modifiers.new("Armature", 'ARMATURE').object = obj
    skin.modifiers.new("Subdivision", 'SUBSURF').levels = 1
    return skin


def build(effectors, n_frames, n_armatures, skin=False, rig="human"):
    """Fresh scene: `n_armatures` metarigs side by side, one keyed goal empty and IK constraint per effector,
    and with `skin` a character-like mesh deformed by each (add_skin)."""
    clear_scene()
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, n_frames
    frames = np.arange(1, n_frames + 1, dtype=np.float64)
    all_paths = [goal_paths(effectors, n_frames, 0.7 * j, rig) for j in range(n_armatures)]  # clears the scene
    rigs = []
    for j, paths in enumerate(all_paths):
        offset = np.array([SPACING * j, 0.0, 0.0])
        obj = add_metarig(f"rig{j}", offset, rig)
        if skin:
            add_skin(obj)
        goals = []
        for i, (bone, count) in enumerate(effectors):
            goal = bpy.data.objects.new(f"goal{j}_{bone}", None)
            scene.collection.objects.link(goal)
            action = keyframes.ensure_action(goal, goal.name + "_path")
            key_linear(goal, action, [("location", axis, "Object Transforms") for axis in range(3)], frames,
                       paths[:, i] + offset)
            con = obj.pose.bones[bone].constraints.new('IK')
            con.target = goal
            con.chain_count = count
            goals.append(goal)
        rigs.append((obj, goals))
    scene.frame_set(1)
    return rigs


def reach_fractions(effectors, n_frames):
    """min, max over frames and two-bone chains of |goal - chain root head| / chain length (rest, armature 0)."""
    paths = goal_paths(effectors, n_frames, 0.0)
    clear_scene()
    obj = add_metarig("probe", (0, 0, 0))
    fr = []
    for i, (bone, count) in enumerate(effectors):
        names = chain_bones(obj, [(bone, count)])
        root = obj.data.bones[names[-1]]
        length = sum(obj.data.bones[n].length for n in names)
        fr.append(np.linalg.norm(paths[:, i] - np.array(root.head_local, dtype=np.float64), axis=1) / length)
        log(f"[bench] reach {bone}: {fr[-1].min():.3f}..{fr[-1].max():.3f}")
    clear_scene()
    fr = np.concatenate(fr)
    return fr.min(), fr.max()


# ---------------------------------------------------------------------------------------------- measuring

def _status_kb(field):
    with open("/proc/self/status") as f:
        m = re.search(rf"^{field}:\s+(\d+)", f.read(), re.M)
    return int(m.group(1)) if m else 0


def _reset_peak():
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _trim_heap():
    """Hands the heap's free memory back to the system (glibc's malloc_trim), so that a measured peak
    does not depend on how much memory earlier runs left free for reuse (a 10000-frame bake measured 1.8
    KB per frame after some runs, 5.0 after others)."""
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


class Peak:
    """Peak RSS growth (MB) over a `with` block, the heap trimmed first."""

    def __enter__(self):
        gc.collect()
        _trim_heap()
        self.hwm = _reset_peak()
        self.rss0 = _status_kb("VmRSS")
        self.max0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return self

    def __exit__(self, *exc):
        if self.hwm:
            self.mb = (_status_kb("VmHWM") - self.rss0) / 1024
        else:
            self.mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - self.max0) / 1024
        return False


def residuals(rigs, effectors, n_frames):
    """(F, n_armatures * k) world distance effector tail -> goal, constraints already removed/muted, and
    the pops in the baked motion: frames where a chain bone turns by more than pinvik.flips.ANGLE in the
    space of what its chain hangs from while its goals move little, counted the same way for both tools
    (pinvik.flips on the poses Blender evaluates)."""
    scene = bpy.context.scene
    for obj, _ in rigs:
        live = [c.name for b, _ in effectors for c in obj.pose.bones[b].constraints if not c.mute]
        assert not live, f"{obj.name}: constraints still active after the bake: {live}"
    out = np.empty((n_frames, len(rigs) * len(effectors)))
    every = [[pb.name for pb in obj.pose.bones] for obj, _ in rigs]
    parents = [np.array([names.index(pb.parent.name) if pb.parent else -1 for pb in obj.pose.bones])
               for names, (obj, _) in zip(every, rigs)]
    chains = [[[names.index(b) for b in chain_bones(obj, [e])] for e in effectors]
              for names, (obj, _) in zip(every, rigs)]
    anchor_of = [flips.anchors(p, c) for p, c in zip(parents, chains)]
    read = [sorted(set(a) | {x for x in a.values() if x >= 0}) for a in anchor_of]  # chain bones and anchors
    poses = [np.tile(np.eye(4), (n_frames, len(names), 1, 1)) for names in every]
    buffers = [np.empty(len(names) * 16, dtype=np.float32) for names in every]
    goal_at = [np.empty((n_frames, len(effectors), 3)) for _ in rigs]
    for f in range(n_frames):
        scene.frame_set(f + 1)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        col = 0
        for r, (obj, goals) in enumerate(rigs):
            mw = obj.matrix_world
            poses[r][f, read[r]] = sampling.pose_matrices(obj, depsgraph, read[r], buffers[r])
            for i, ((bone, _), goal) in enumerate(zip(effectors, goals)):
                out[f, col] = (mw @ obj.pose.bones[bone].tail - goal.matrix_world.translation).length
                goal_at[r][f, i] = goal.matrix_world.translation
                col += 1
    scene.frame_set(1)
    rotations_of = []  # per rig, (F, chain bones, 3, 3): each chain bone's rotation in armature space
    for r in range(len(rigs)):
        bones = sorted({b for chain in chains[r] for b in chain})
        m = poses[r][:, bones, :3, :3]
        rotations_of.append(m / np.linalg.norm(m[..., :, :1], axis=-2, keepdims=True))
    pops = 0
    frames = np.arange(1.0, n_frames + 1)
    for r, (obj, _) in enumerate(rigs):
        bones = sorted(anchor_of[r])
        lengths = np.array([obj.data.bones[n].length for n in every[r]])
        turns = pk.frame_turns(flips.in_anchor_space(poses[r], bones, anchor_of[r]))
        found = flips.find(frames, turns, bones, every[r], chains[r], lengths, goal_at[r])
        pops += sum(len(v) for v in found.values())
    return out, pops, np.concatenate(rotations_of, axis=1)


def stats(r):
    return float(np.median(r)), float(np.percentile(r, 99)), float(r.max())


def bake_blender(effectors, n_frames, n_armatures, skin=False, rig="human", measure=True):
    rigs = build(effectors, n_frames, n_armatures, skin, rig)
    bpy.ops.object.select_all(action='DESELECT')
    for obj, _ in rigs:
        obj.select_set(True)
    bpy.context.view_layer.objects.active = rigs[0][0]
    bpy.ops.object.mode_set(mode='POSE')
    n_keyed = 0
    for obj, _ in rigs:
        chosen = set(chain_bones(obj, effectors))
        for b in obj.data.bones:
            compat.select_bone(obj, b.name, b.name in chosen)
        n_keyed += len(chosen)
    assert len(bpy.context.selected_pose_bones) == n_keyed
    with Peak() as peak:
        t0 = time.perf_counter()
        result = bpy.ops.nla.bake(frame_start=1, frame_end=n_frames, step=1, only_selected=True,
                                  visual_keying=True, clear_constraints=True, bake_types={'POSE'})
        seconds = time.perf_counter() - t0
    assert result == {'FINISHED'}, result
    bpy.ops.object.mode_set(mode='OBJECT')
    res, pops, rot = residuals(rigs, effectors, n_frames) if measure else (None, None, None)
    return {"seconds": seconds, "peak_mb": peak.mb, "bones": n_keyed, "res": res, "pops": pops, "rot": rot}


def sweep_seconds(rigs, n_frames):
    """A bare frame_set sweep over the range with every IK constraint muted and nothing hidden."""
    cons = [c for obj, _ in rigs for pb in obj.pose.bones for c in pb.constraints if not c.mute]
    for c in cons:
        c.mute = True
    scene = bpy.context.scene
    t0 = time.perf_counter()
    for f in range(1, n_frames + 1):
        scene.frame_set(f)
    seconds = time.perf_counter() - t0
    for c in cons:
        c.mute = False
    scene.frame_set(1)
    return seconds


def frame_set_floor_seconds(rigs, n_frames):
    """The issue's floor: a bare frame_set sweep of exactly what the bake must evaluate, the goals (and
    what they hang from): every other object disabled in the viewport, every IK muted."""
    cons = [c for obj, _ in rigs for pb in obj.pose.bones for c in pb.constraints if not c.mute]
    needed = set()
    for _, goals in rigs:
        for goal in goals:
            while goal is not None:
                needed.add(goal.name)
                goal = goal.parent
    hidden = [obj for obj in bpy.context.scene.objects if obj.name not in needed and not obj.hide_viewport]
    scene = bpy.context.scene
    try:
        for c in cons:
            c.mute = True
        for obj in hidden:
            obj.hide_viewport = True
        t0 = time.perf_counter()
        for f in range(1, n_frames + 1):
            scene.frame_set(f)
        return time.perf_counter() - t0
    finally:
        for obj in hidden:
            obj.hide_viewport = False
        for c in cons:
            c.mute = False
        scene.frame_set(1)


def floor_seconds(rigs, n_frames, frame_set_floor):
    """The least evaluation that tells the goals on every frame, done bare: each goal moved only by its
    own F-curves (what the bake reads without frame_set) has them evaluated on every frame; should any
    goal need the scene, the frame_set floor (given) instead (what the bake's sampler does then)."""
    from pinvik import fcurve_sampling, keyframes, sampling
    scene = bpy.context.scene
    enabled = sampling._enabled_objects(bpy.context.view_layer)
    goals = [g for _, gs in rigs for g in gs]
    frames = [float(f) for f in range(1, n_frames + 1)]
    if not all(fcurve_sampling.direct(g, scene, enabled) for g in goals):
        return frame_set_floor
    curves = [fc.evaluate for g in goals for fc in keyframes.object_fcurves(g, g.animation_data.action)]
    t0 = time.perf_counter()
    for evaluate in curves:
        [evaluate(f) for f in frames]
    return time.perf_counter() - t0


def bake_pinvik(effectors, n_frames, n_armatures, skin=False, rig="human", measure=True):
    rigs = build(effectors, n_frames, n_armatures, skin, rig)
    # The floors are timed on every run (timed() keeps the fastest of each, as of the bake): one sweep
    # alone swings by a third from minute to minute on this machine.
    sweep = sweep_seconds(rigs, n_frames)
    frame_set_floor = frame_set_floor_seconds(rigs, n_frames)
    floor = floor_seconds(rigs, n_frames, frame_set_floor)
    reports, calls = [], []
    with Peak() as peak:
        t0 = time.perf_counter()  # several armatures: one api.bake call, one frame_set sweep for all
        reports = pinvik.api.bake([obj for obj, _ in rigs], 1, n_frames, source="constraints", after="mute")
        seconds = time.perf_counter() - t0
        calls.append(seconds)
    own = np.concatenate([r.residuals for r in reports], axis=1)
    res, pops, rot = residuals(rigs, effectors, n_frames) if measure else (None, None, None)
    not_conv = int(sum((~r.converged).sum() for r in reports))
    return {"seconds": seconds, "peak_mb": peak.mb, "bones": sum(len(r.bones) for r in reports),
            "res": res, "pops": pops, "rot": rot, "calls": calls, "sweep": sweep, "floor": floor, "frame_set_floor": frame_set_floor,
            "own_max": float(own.max()), "not_converged": not_conv,
            "iterations": float(np.mean([r.iterations.mean() for r in reports])),
            "timings": reports[0].timings, "flips": sum(r.summary()["flips"] for r in reports)}


# ---------------------------------------------------------------------------------------------- output

def table(headers, rows):
    cells = [headers] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    line = lambda r: "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
    out = [line(cells[0]), "  ".join("-" * w for w in widths)] + [line(r) for r in cells[1:]]
    return "\n".join(out)


def e(x):
    return f"{x:.1e}"


REPEAT_BELOW = 5.0  # a bake faster than this (seconds) is run 3 times and the fastest counts; the same for both


def timed(fn, *args):
    first = fn(*args)
    runs = [first["seconds"]]
    if first["seconds"] < REPEAT_BELOW:
        for _ in range(2):
            again = fn(*args, measure=False)
            runs.append(again["seconds"])
            if "calls" in again and again["seconds"] < min(runs[:-1]):
                first["calls"], first["timings"] = again["calls"], again["timings"]
            for key in ("sweep", "floor", "frame_set_floor"):  # PinvIK's rows: the fastest of each floor
                if key in again:
                    first[key] = min(first[key], again[key])
    first["runs"], first["seconds"] = len(runs), min(runs)
    return first


def run_row(label, effectors, n_frames, n_armatures, blender=True, skin=False, rig="human"):
    log(f"[bench] {label}, {n_frames} frames, {n_armatures} rig(s): PinvIK ...")
    p = timed(bake_pinvik, effectors, n_frames, n_armatures, skin, rig)
    b = None
    if blender:
        log(f"[bench] {label}, {n_frames} frames, {n_armatures} rig(s): Blender ...")
        b = timed(bake_blender, effectors, n_frames, n_armatures, skin, rig)
    return {"label": label, "frames": n_frames, "armatures": n_armatures, "p": p, "b": b}


HEAD_CMP = ["case", "frames", "rigs", "bones", "tool", "runs", "bake s", "ms/frame", "median m", "p99 m", "max m",
            "pops", "from Blender rad", "peak MB", "ratio"]


def mean_turn(a, b):
    """Mean angle (rad) between two tools' chain-bone rotations, (F, m, 3, 3) each."""
    c = (np.einsum("fbij,fbij->fb", a, b) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)).mean())


def compare_rows(rows):
    out = []
    for r in rows:
        p, b = r["p"], r["b"]
        for tool, d in (("Blender", b), ("PinvIK", p)):
            if d is None:
                out.append([r["label"], r["frames"], r["armatures"], "", tool, "", "skipped", "", "", "", "", "", "", "", ""])
                continue
            med, p99, mx = stats(d["res"])
            ratio = f"{b['seconds'] / p['seconds']:.1f}x" if (tool == "PinvIK" and b is not None) else ""
            out.append([r["label"], r["frames"], r["armatures"], d["bones"], tool, d["runs"], f"{d['seconds']:.3f}",
                        f"{1000 * d['seconds'] / r['frames']:.3f}", e(med), e(p99), e(mx), d["pops"],
                        f"{mean_turn(d['rot'], b['rot']):.3f}" if (tool == "PinvIK" and b is not None) else "",
                        f"{max(0.0, d['peak_mb']):.1f}", ratio])
    return table(HEAD_CMP, out)


def pinvik_detail(rows):
    out = []
    for r in rows:
        p = r["p"]
        t = p["timings"]
        out.append([r["label"], r["frames"], r["armatures"], f"{p['iterations']:.1f}", p["not_converged"],
                    e(p["own_max"]), e(stats(p["res"])[2]), f"{p['sweep']:.3f}", f"{p['frame_set_floor']:.4f}",
                    f"{min(p['calls']) / p['frame_set_floor']:.2f}x", f"{p['floor']:.4f}",
                    f"{min(p['calls']) / p['floor']:.1f}x",
                    " ".join(f"{c:.3f}" for c in p["calls"]),
                    " / ".join(f"{1000 * t[k]:.0f}" for k in ("sample", "solve", "write", "other")), p["flips"]])
    return table(["case", "frames", "rigs", "mean iter", "not conv", "reported max m", "measured max m",
                  "sweep s", "frame_set floor s", "bake / it", "strict floor s", "bake / it", "api.bake calls s", "sample / solve / write / other ms", "flips"], out)


def main():
    if not hasattr(bpy.types.Object, "pinvik"):  # Blender as a module: nothing enabled the add-on
        pinvik.register()
    addon_utils.enable("rigify", default_set=True)
    wall = time.perf_counter()
    print(f"PinvIK bake vs Blender {bpy.app.version_string} nla.bake (Standard/LEGACY solver)"
          f"{'  [--quick]' if QUICK else ''}")
    lo, hi = reach_fractions(LIMBS, max(SCALE_FRAMES + [LIMB_FRAMES]))
    print(f"limb goals: distance from chain root = {100 * lo:.0f}%..{100 * hi:.0f}% of chain length (reachable)")

    cases = [run_row("limbs 4x2", LIMBS, LIMB_FRAMES, 1),
             run_row("body 5 to root", BODY, BODY_FRAMES, 1),
             run_row("limbs 4x2, skinned", LIMBS, LIMB_FRAMES, 1, skin=True),
             run_row("cat: ear, eye, 2 fingers", ANIMAL, LIMB_FRAMES, 1, rig="cat")]
    print("\n(1), (2) Cases: one metarig, Blender bake vs PinvIK bake; residual = world effector-tail-to-goal distance;"
          " pops = frames where a chain bone turns > 0.5 rad while its goals hardly move;"
          "\nfrom Blender rad = mean angle between the two bakes' chain bones (armature space), over bones and frames."
          f"\n'skinned': the limb case with a mesh deformed by the rig ({SKIN_VERTS} vertices, Armature then "
          "Subdivision level 1)")
    print(compare_rows(cases))

    limb_row = cases[0]
    by_frames, skipped = [], []
    for n in SCALE_FRAMES:
        if n == LIMB_FRAMES:
            by_frames.append(limb_row)
            continue
        run_b = n <= BLENDER_MAX_FRAMES
        if not run_b:
            skipped.append(n)
        by_frames.append(run_row("limbs 4x2", LIMBS, n, 1, blender=run_b))
    print("\n(3a) Scaling with frames (limbs case, one metarig)")
    print(compare_rows(by_frames))
    measured = sorted((r for r in by_frames if r["b"] is not None), key=lambda r: r["frames"])
    if skipped and len(measured) >= 2:
        # Blender's growth as measured here (3.4's bake is about quadratic, 5.3's about linear).
        (n1, t1), (n2, t2) = [(r["frames"], r["b"]["seconds"]) for r in measured[-2:]]
        power = np.log(t2 / t1) / np.log(n2 / n1)
        est = ", ".join(f"{n}: ~{t2 * (n / n2) ** power:.0f} s" for n in skipped)
        print(f"Blender skipped at {', '.join(map(str, skipped))} frames (estimate from its measured growth, "
              f"time ~ frames^{power:.2f} between {n1} and {n2} frames: {est})")

    by_rigs = []
    for n in ARMATURE_COUNTS:
        if n == 1 and ARMATURE_FRAMES == LIMB_FRAMES:
            by_rigs.append(limb_row)
            continue
        by_rigs.append(run_row("limbs 4x2", LIMBS, ARMATURE_FRAMES, n))
    print(f"\n(3b) Scaling with armatures (limbs case, {ARMATURE_FRAMES} frames; Blender: one nla.bake of all "
          f"armatures in multi-object Pose Mode; PinvIK: one api.bake call for all armatures)")
    print(compare_rows(by_rigs))

    print("\nPinvIK detail: mean solver iterations per frame, frames not converged, its reported max residual vs the "
          "measured one,\na bare frame_set sweep of the same scene with all IK muted and nothing hidden (what sampling would cost if it evaluated the armature), "
          "\nthe frame_set floor (the issue's): a bare frame_set sweep of what the bake must evaluate (the goals: every other "
          "object disabled, every IK muted) and the bake's time over it,"
          "\nthe strict floor: the least evaluation that tells the goals on every frame, done bare (their F-curves evaluated, "
          "or the frame_set floor when a goal needs the scene) and the bake's time over it, "
          "each api.bake call's time, and where the fastest call's time went (BakeReport.timings: sample / solve / write / other)")
    print(pinvik_detail(cases + [r for r in by_frames if r is not limb_row] + [r for r in by_rigs if r is not limb_row]))

    print("\nGoals per case: >= 30x Blender's bake, every target's max residual no worse than Blender's, within 2x "
          "of the frame_set floor, no pops")
    for r in cases:
        b, p = r["b"], r["p"]
        speed = b["seconds"] / p["seconds"]
        worse = [i for i in range(p["res"].shape[1]) if p["res"][:, i].max() > b["res"][:, i].max()]
        floor = p["seconds"] / p["frame_set_floor"]
        print(f"  {r['label']}: {speed:.1f}x {'MET' if speed >= 30 else 'NOT MET'}; residual per target "
              f"{'MET' if not worse else 'NOT MET (targets ' + ', '.join(str(i) for i in worse) + ')'}; "
              f"{floor:.2f}x the frame_set floor {'MET' if floor <= 2 else 'NOT MET'} "
              f"({p['seconds'] / p['floor']:.1f}x the strict floor); pops {p['pops']} "
              f"{'MET' if p['pops'] == 0 else 'NOT MET'}")
    if len(by_frames) >= 2:
        a, z = by_frames[0], by_frames[-1]
        print(f"PinvIK per-frame time {1000 * a['p']['seconds'] / a['frames']:.3f} ms at {a['frames']} frames, "
              f"{1000 * z['p']['seconds'] / z['frames']:.3f} ms at {z['frames']}; peak memory per frame "
              f"{1024 * z['p']['peak_mb'] / z['frames']:.1f} KB at {z['frames']}")
    print(f"\nbenchmark wall time {time.perf_counter() - wall:.1f} s")


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    sys.stderr.flush()
    if not bpy.app.binary_path:  # bpy as a module can hang in its exit handlers (blender-notes.md)
        import os
        os._exit(0)
