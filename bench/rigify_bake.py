"""The generated Rigify human rig baked from its own IK constraints: Blender's nla.bake of the 8 IK chain
bones beside pinvik.api.bake, with the rig's own evaluation (a bare frame_set sweep) as the floor.

    tools/bpy.sh 5.3 bench/rigify_bake.py -- [--quick]         (also 4.5, 5.0)
    tools/blender.sh -b --factory-startup --python-exit-code 1 --python bench/rigify_bake.py -- [--quick]

The goals of a Rigify limb are bones of the rig itself (MCH-*_ik_target, which follow the IK controls
through constraints), so every bake must evaluate the whole rig on every frame: that sweep is the floor.
The IK controls (hands, feet) are keyed on 5 frames along reachable paths (tests/blender/rigs.py),
IK on, the chains' IK Stretch 0 and no pole, as in the tests; each tool bakes a freshly opened copy.

  sweep (IK live)   frame_set over the range as the rig plays, IK constraints acting
  floor             frame_set over the range with the IK constraints silenced (what PinvIK's sampling does)
  Blender           bpy.ops.nla.bake(only_selected=True, visual_keying=True, use_current_action=True,
                    bake_types={'POSE'}) of the 8 chain bones (thigh_ik, MCH-shin_ik, upper_arm_ik,
                    MCH-forearm_ik; their hidden bone collections shown so that they can be selected)
  PinvIK            pinvik.api.bake(rig, 1, F, source="constraints", after="mute"), defaults
Residuals after each bake: the chain tips' distance to their goal bones, IK muted, over every frame.
"""
import os
import sys
import tempfile
import time

import bpy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests", "blender"))  # the rig and its animation, as tested
import rigs  # noqa: E402

import pinvik  # noqa: E402

if not hasattr(bpy.types.Object, "pinvik"):
    pinvik.register()

ARGS = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
FRAMES = 100 if "--quick" in ARGS else 1000
TIPS = [tip for _, (_, tip, _, _) in rigs.RIGIFY_LIMBS.items()]
CHAIN = [b for root, tip, _, _ in rigs.RIGIFY_LIMBS.values() for b in (root, tip)]


def fresh(path=None):
    """The animated rig, from the saved file after the first call (the same data for every run)."""
    if path is not None:
        return rigs.open_rig(path), path
    rig = rigs.rigify_rig()
    rigs.animate_rigify_limbs(rig, np.random.default_rng(3), frames=(1, FRAMES // 4, FRAMES // 2,
                                                                     3 * FRAMES // 4, FRAMES))
    path = os.path.join(tempfile.mkdtemp(prefix="pinvik-bench-"), "animated.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path, copy=True)
    return rig, path


def silence(rig):
    """Every IK constraint of the rig off (influence 0 too: its drivers set their mute)."""
    for tip in TIPS:
        for con in rig.pose.bones[tip].constraints:
            con.mute, con.influence = True, 0.0


def sweep(rig):
    scene = bpy.context.scene
    t0 = time.perf_counter()
    for f in range(1, FRAMES + 1):
        scene.frame_set(f)
    return time.perf_counter() - t0


def misses(rig):
    """(F, 4) distance from each chain tip to its goal bone, as Blender evaluates the baked keys."""
    scene, out = bpy.context.scene, []
    goals = {tip: rig.pose.bones[tip].constraints["IK"].subtarget for tip in TIPS}
    silence(rig)
    for f in range(1, FRAMES + 1):
        scene.frame_set(f)
        out.append([(rig.pose.bones[t].tail - rig.pose.bones[goals[t]].head).length for t in TIPS])
    return np.array(out)


def blender_bake(path):
    rig, _ = fresh(path)
    # Rigify keeps its MCH bones in hidden collections (layers in 3.x); nla.bake keys only visible bones.
    if hasattr(rig.data, "collections_all"):
        for c in rig.data.collections_all:
            c.is_visible = True
    else:
        rig.data.layers = [True] * 32
    for name in CHAIN:
        rig.data.bones[name].hide = False
    bpy.ops.object.mode_set(mode='POSE')
    for b in rig.data.bones:
        pinvik.compat.select_bone(rig, b.name, b.name in CHAIN)
    assert sorted(pb.name for pb in bpy.context.selected_pose_bones) == sorted(CHAIN)
    t0 = time.perf_counter()
    # Into the current action: the IK controls' keys (which move the goals) must stay.
    assert bpy.ops.nla.bake(frame_start=1, frame_end=FRAMES, step=1, only_selected=True, visual_keying=True,
                            use_current_action=True, bake_types={'POSE'}) == {'FINISHED'}
    seconds = time.perf_counter() - t0
    bpy.ops.object.mode_set(mode='OBJECT')
    return seconds, misses(rig)


def pinvik_bake(path):
    rig, _ = fresh(path)
    t0 = time.perf_counter()
    report = pinvik.api.bake(rig, 1, FRAMES, source="constraints", after="mute")
    seconds = time.perf_counter() - t0
    return seconds, report, misses(rig)


def main():
    rig, path = fresh()
    n_bones = len(rig.data.bones)
    live = sweep(rig)
    silence(rig)
    floor = sweep(rig)
    b_sec, b_miss = min((blender_bake(path) for _ in range(2)), key=lambda r: r[0])
    p_sec, report, p_miss = min((pinvik_bake(path) for _ in range(3)), key=lambda r: r[0])
    ms = lambda s: f"{1000 * s / FRAMES:.3f}"  # noqa: E731
    print(f"Rigify generated human rig ({n_bones} bones), {FRAMES} frames, Blender "
          f"{bpy.app.version_string}, 8 IK chain bones")
    print(f"  sweep, IK live         {ms(live)} ms/frame")
    print(f"  floor (IK silenced)    {ms(floor)} ms/frame")
    print(f"  Blender nla.bake       {ms(b_sec)} ms/frame   max miss {b_miss.max():.1e} m, median {np.median(b_miss):.1e}")
    t = report.timings
    print(f"  PinvIK api.bake        {ms(p_sec)} ms/frame   max miss {p_miss.max():.1e} m, median {np.median(p_miss):.1e}"
          f"   (sample {ms(t['sample'])}, solve {ms(t['solve'])}, write {ms(t['write'])}, other {ms(t['other'])})")
    print(f"  PinvIK / floor {p_sec / floor:.2f}x; Blender / PinvIK {b_sec / p_sec:.1f}x; flips "
          f"{report.summary()['flips']}; frames not converged {int((~report.converged).sum())}")


main()
sys.stdout.flush()
os._exit(0)  # bpy as a module can hang in its exit handlers (see tests/blender/conftest.py)
