"""Several overlapping targets on Rigify's animal metarigs: do the defaults reach what more restarts reach,
and does an unreachable target leave the others alone?

    tools/bpy.sh 5.3 bench/multi_target.py [-- --seeds N]
    tools/blender.sh -b --factory-startup --python-exit-code 1 --python bench/multi_target.py

For each metarig (horse, cat, wolf, bird, shark) the effectors are chosen the same way: the bone that
the most leaves' 3-bone chains pass through (the hub: the head or the face, as it turns out), and up to
four of those leaves by name (ears, eyes, lips, fingers...), chain length 3, position goals. For each
seed the chain bones take a random pose (each axis uniform in +-0.6 rad about the rest), the effector
tails of that pose become the goals (empties), the pose goes back to the rest pose, and
`pinvik.api.solve` runs:

  defaults       the armature's PinvIK settings and the native defaults (restarts=20)
  restarts=50    the same call with pk.Options(restarts=50)
  + unreachable  the defaults with one more target, another leaf whose chain shares a bone with theirs
                 (so it is in their group), its goal 100 m away: every other target must end as it does
                 without it (within tolerance when it was, and otherwise no more than 1e-6 m worse)

A target counts as reached at <= 1e-5 m (the default tolerance). Blender's own Standard solver is run
on the same goals as IK constraints for reference (frame evaluation with the constraints on).
"""
import sys
import time

import bpy
import addon_utils  # noqa: E402 (bpy as a module puts it on the path)
import mathutils
import numpy as np

import pinvik
from pinvik import api, native

RIGS = ("horse", "cat", "wolf", "bird", "shark")
TOL = 1e-5


def args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    seeds = 6
    if "--seeds" in argv:
        seeds = int(argv[argv.index("--seeds") + 1])
    return seeds


def clear_scene():
    if bpy.context.object is not None and bpy.context.object.mode != 'OBJECT':
        bpy.ops.object.mode_set(mode='OBJECT')
    for coll in (bpy.data.objects, bpy.data.armatures, bpy.data.actions):
        for item in list(coll):
            coll.remove(item)


def add_metarig(kind):
    bpy.ops.object.select_all(action='DESELECT')
    getattr(bpy.ops.object, f"armature_{kind}_metarig_add")()
    obj = bpy.context.object
    obj.pose.ik_solver = 'LEGACY'
    return obj


def chain(bone, count=3):
    out = []
    while bone is not None and len(out) < count:
        out.append(bone.name)
        bone = bone.parent
    return out


def head_effectors(obj, limit=4):
    """Up to `limit` leaves whose 3-bone chains meet at one bone (the hub with the most such leaves, by
    name on ties), and the leaves left over whose chains reach that hub's chains (candidates for the
    out-of-reach target: the same group)."""
    bones = obj.data.bones
    leaves = sorted((b for b in bones if not b.children and len(chain(b)) == 3), key=lambda b: b.name)
    through = {}
    for leaf in leaves:
        for name in chain(leaf):
            through.setdefault(name, []).append(leaf.name)
    hub = max(sorted(through), key=lambda h: len(through[h]))
    chosen = through[hub][:limit]
    mine = {b for e in chosen for b in chain(bones[e])}
    others = [b.name for b in leaves if b.name not in chosen and set(chain(b)) & mine]
    others += [b.name for b in leaves if b.name not in chosen and b.name not in others]
    return chosen, hub, others


def random_pose(obj, bones, rng):
    for name in bones:
        pb = obj.pose.bones[name]
        pb.rotation_mode = 'XYZ'
        pb.rotation_euler = rng.uniform(-0.6, 0.6, 3)


def rest_pose(obj):
    for pb in obj.pose.bones:
        pb.rotation_mode = 'XYZ'
        pb.rotation_euler = (0, 0, 0)
        pb.rotation_quaternion = (1, 0, 0, 0)
        pb.location = (0, 0, 0)
        pb.scale = (1, 1, 1)


def tail_world(obj, name):
    bpy.context.view_layer.update()
    return obj.matrix_world @ obj.pose.bones[name].tail


def add_target(obj, bone, location):
    empty = bpy.data.objects.new(f"goal_{bone}", None)
    bpy.context.scene.collection.objects.link(empty)
    empty.location = location
    t = obj.pinvik.targets.add()
    t.bone, t.goal, t.chain_count = bone, empty, 3
    return t


def distances(obj, targets):
    bpy.context.view_layer.update()
    return np.array([(tail_world(obj, t.bone) - t.goal.matrix_world.translation).length for t in targets])


def solve(obj, targets, options=None):
    rest_pose(obj)
    bpy.context.view_layer.update()
    start = time.perf_counter()
    report = api.solve(obj, targets=targets, options=options, insert_keyframes=False)
    seconds = time.perf_counter() - start
    return distances(obj, targets), report, seconds


def blender_solve(obj, targets):
    """Blender's Standard solver on the same goals: IK constraints, evaluated."""
    rest_pose(obj)
    made = []
    for t in targets:
        c = obj.pose.bones[t.bone].constraints.new('IK')
        c.target, c.chain_count = t.goal, 3
        made.append((obj.pose.bones[t.bone], c))
    bpy.context.view_layer.update()
    d = distances(obj, targets)
    for pb, c in made:
        pb.constraints.remove(c)
    bpy.context.view_layer.update()
    return d


def run(kind, seed, pk):
    clear_scene()
    obj = add_metarig(kind)
    effectors, hub, others = head_effectors(obj)
    rng = np.random.default_rng(seed)
    moved = sorted({b for e in effectors for b in chain(obj.data.bones[e])})
    random_pose(obj, moved, rng)
    goals = {e: tail_world(obj, e).copy() for e in effectors}
    rest_pose(obj)
    for e in effectors:
        add_target(obj, e, goals[e])
    targets = list(obj.pinvik.targets)  # fetched after every add: adding moves the collection's items
    d_default, rep, sec = solve(obj, targets)
    d_fifty, _, sec50 = solve(obj, targets, pk.Options(restarts=50))
    d_blender = blender_solve(obj, targets)
    row = {"rig": kind, "seed": seed, "effectors": effectors, "hub": hub, "default": d_default, "fifty": d_fifty,
           "blender": d_blender, "ms": 1e3 * sec, "ms50": 1e3 * sec50, "iterations": rep.iterations}
    if others:  # one more target, out of reach, on a leaf of the head's tree
        add_target(obj, others[0], (obj.matrix_world @ obj.pose.bones[others[0]].tail) + mathutils.Vector((100.0, 0, 0)))
        d_with, _, _ = solve(obj, list(obj.pinvik.targets))
        row["with_far"] = d_with[:-1]
        row["far"] = others[0]
    return row


def main():
    if not hasattr(bpy.types.Object, "pinvik"):
        pinvik.register()
    addon_utils.enable("rigify", default_set=True)
    pk = native.require()
    seeds = args()
    print(f"PinvIK multi-target benchmark, Blender {bpy.app.version_string}, {seeds} seeds per metarig; "
          f"reached = residual <= {TOL:g} m")
    rows = [run(kind, seed, pk) for kind in RIGS for seed in range(seeds)]
    header = (f"{'rig':6s} {'seed':>4s} {'targets':>7s} {'defaults max':>12s} {'restarts=50 max':>15s} "
              f"{'Blender max':>11s} {'ms':>6s} {'ms (50)':>7s} {'50 reaches, defaults miss':>25s} "
              f"{'changed by unreachable':>22s}")
    print(header)
    missed = changed = reached_50 = reached_default = reached_blender = total = 0
    for r in rows:
        fifty_ok, default_ok = r["fifty"] <= TOL, r["default"] <= TOL
        miss = int(np.sum(fifty_ok & ~default_ok))
        ch = 0
        if "with_far" in r:
            was_ok = r["default"] <= TOL
            ch = int(np.sum(np.where(was_ok, r["with_far"] > TOL, r["with_far"] > r["default"] + 1e-6)))
        missed += miss
        changed += ch
        total += len(r["default"])
        reached_50 += int(np.sum(fifty_ok))
        reached_default += int(np.sum(default_ok))
        reached_blender += int(np.sum(r["blender"] <= TOL))
        print(f"{r['rig']:6s} {r['seed']:4d} {len(r['default']):7d} {r['default'].max():12.2e} "
              f"{r['fifty'].max():15.2e} {r['blender'].max():11.2e} {r['ms']:6.1f} {r['ms50']:7.1f} "
              f"{miss:25d} {ch if 'with_far' in r else '-':>22}")
    print(f"targets reached: defaults {reached_default}/{total}, restarts=50 {reached_50}/{total}, "
          f"Blender {reached_blender}/{total}; reached by restarts=50 but not the defaults: {missed}; "
          f"targets an unreachable one changed: {changed}")
    print("effectors per rig: " + "; ".join(f"{r['rig']}: {', '.join(r['effectors'])} through {r['hub']} "
                                           f"(+ far: {r.get('far', '-')})"
                                           for r in rows if r["seed"] == 0))


main()
