"""The rig Rigify generates, baked from its own IK constraints as a drop-in: chains where Blender's live
IK puts them, its pole switch followed frame by frame, its rig still working afterwards."""
import bpy
import numpy as np
import pytest

import pinvik
import rigs
from pinvik.errors import PinvikError

CHAINS = [name for root, tip, _, _ in rigs.RIGIFY_LIMBS.values() for name in (root, tip)]
TIPS = {tip: control for control, (_, tip, _, _) in rigs.RIGIFY_LIMBS.items()}
# What the generated rig deforms with: they copy the IK chains while IK is on.
ORG = ["ORG-upper_arm.L", "ORG-forearm.L", "ORG-upper_arm.R", "ORG-forearm.R",
       "ORG-thigh.L", "ORG-shin.L", "ORG-thigh.R", "ORG-shin.R"]
FRAMES = range(1, 251)


def _goal_of(rig, tip):
    """The head of the bone the tip's IK constraints pull to (Rigify's MCH-*_ik_target)."""
    return rigs.f64(rig.pose.bones[rig.pose.bones[tip].constraints["IK"].subtarget].head)


@pytest.mark.parametrize("poles", [False, True], ids=["no-pole", "pole"])
def test_a_bake_from_the_ik_constraints_puts_the_chains_where_blenders_ik_does(poles):
    rig = rigs.rigify_rig()
    rigs.animate_rigify_limbs(rig, np.random.default_rng(3 + poles), poles=poles)
    live = rigs.heads_tails(rig, CHAINS + ORG, FRAMES)
    report = pinvik.api.bake(rig, 1, 250, source="constraints", after="mute")
    # Both constraints of each limb are read; on every frame the one the switch leaves on is solved.
    assert sorted(report.targets) == sorted(list(TIPS) * 2)
    which = 1 if poles else 0  # IK.001 is the one with the pole
    assert all(report.active[:, i].all() == (i % 2 == which) for i in range(8))
    assert report.residuals.max() <= 1e-5 and report.target_converged.all()
    for tip in TIPS:  # muted for good: influence 0 too, as a driver sets their mute
        for con in rig.pose.bones[tip].constraints:
            assert con.mute and con.influence == 0.0
    baked = rigs.heads_tails(rig, CHAINS + ORG, FRAMES)
    gap = np.linalg.norm(baked - live, axis=-1).max(axis=(0, 2))
    print("largest head/tail gap to Blender's live IK per bone (m):", dict(zip(CHAINS + ORG, gap.round(7))))
    assert gap.max() <= 1e-4
    # Rigify's switches still drive the rig: with a limb in FK its ORG bones leave the baked chain.
    props = rig.pose.bones["upper_arm_parent.L"]
    props["IK_FK"] = 1.0
    rig.update_tag()
    bpy.context.view_layer.update()
    assert np.linalg.norm(rigs.f64(rig.pose.bones["ORG-forearm.L"].tail - rig.pose.bones["forearm_fk.L"].tail)) <= 1e-5
    props["IK_FK"] = 0.0
    rig.update_tag()
    # The keys are on the chain bones, in their own rotation modes (ZXY Euler roots, quaternion tips).
    fcurves = {fc.data_path for fc in rig.animation_data.action.fcurves} if hasattr(
        rig.animation_data.action, "fcurves") else set()
    for root, tip, _, _ in rigs.RIGIFY_LIMBS.values():
        assert rig.pose.bones[root].rotation_mode == 'ZXY' and rig.pose.bones[tip].rotation_mode == 'QUATERNION'
        if fcurves:
            assert f'pose.bones["{root}"].rotation_euler' in fcurves
            assert f'pose.bones["{tip}"].rotation_quaternion' in fcurves


def test_the_pole_switch_animated_during_the_shot_switches_the_target_with_it():
    rig = rigs.rigify_rig()
    rigs.animate_rigify_limbs(rig, np.random.default_rng(5), poles=True)
    for _, _, _, switch in rigs.RIGIFY_LIMBS.values():  # pole off, on from frame 100 to 179, off again
        props = rig.pose.bones[switch]
        for frame, on in ((1, False), (99, False), (100, True), (179, True), (180, False)):  # 3.4: an int, eased
            props["pole_vector"] = on
            props.keyframe_insert('["pole_vector"]', frame=frame)
    live = rigs.heads_tails(rig, CHAINS, FRAMES)
    report = pinvik.api.bake(rig, 1, 250, source="constraints", after="mute")
    frames = np.asarray(report.frames)
    with_pole = (frames >= 100) & (frames < 180)
    for i, name in enumerate(report.targets):
        assert np.array_equal(report.active[:, i], with_pole if i % 2 else ~with_pole), name
    assert report.residuals.max() <= 1e-5
    gap = np.linalg.norm(rigs.heads_tails(rig, CHAINS, FRAMES) - live, axis=-1).max(axis=(0, 2))
    print("largest gap per bone (m):", dict(zip(CHAINS, gap.round(7))))
    assert gap.max() <= 1e-4
    assert not report.flips  # the switch turns the chains on its frames: a cut, not a pop


def test_limbs_stretched_out_of_reach_come_back_bent_the_way_blenders_ik_bends_them():
    """Every IK control a quarter of the way to its limb's root on frames 1 and 80, pulled out to 1.5
    times the limb's reach on frame 40: knees and elbows bend again as they did (and as Blender's IK
    bends them), not backwards."""
    from mathutils import Matrix
    rig = rigs.rigify_rig()
    rigs.animate_rigify_limbs(rig, np.random.default_rng(13), frames=(1,))  # IK on, no pole
    bpy.context.scene.frame_set(1)
    for control, (root, tip, _, _) in rigs.RIGIFY_LIMBS.items():
        pb = rig.pose.bones[control]
        base, head = rigs.f64(rig.pose.bones[root].head), rigs.f64(pb.head)
        reach = rig.pose.bones[root].length + rig.pose.bones[tip].length
        turn = pb.matrix.to_quaternion().to_matrix().to_4x4()
        for frame, where in ((1, head + 0.25 * (base - head)), (80, head + 0.25 * (base - head)),
                             (40, base + 1.5 * reach * (head - base) / np.linalg.norm(head - base))):
            pb.matrix = Matrix.Translation(where) @ turn
            bpy.context.view_layer.update()
            pb.keyframe_insert("location", frame=frame)
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = 1, 80
    ends = [*range(1, 6), *range(76, 81)]
    live = rigs.heads_tails(rig, CHAINS, ends)
    report = pinvik.api.bake(rig, 1, 80, source="constraints", after="mute")
    on, at = report.active, {f: i for i, f in enumerate(report.frames)}
    assert not report.target_converged[at[40]][on[at[40]]].any()  # all four out of reach there
    assert all(report.target_converged[at[f]][on[at[f]]].all() for f in ends)
    gap = np.linalg.norm(rigs.heads_tails(rig, CHAINS, ends) - live, axis=-1).max(axis=(0, 2))
    print("largest gap to Blender's live IK per bone (m), before and after the stretch:",
          dict(zip(CHAINS, gap.round(7))))
    assert gap.max() <= 2e-4  # a knee or elbow come back bent another way is 0.3-0.9 m off
    assert not report.flips


def test_with_ik_stretch_every_effector_reaches_its_goal_where_blenders_does():
    rig = rigs.rigify_rig()
    rigs.animate_rigify_limbs(rig, np.random.default_rng(7), ik_stretch=0.1)  # Rigify's own setting
    frames = range(1, 251, 3)
    live = rigs.heads_tails(rig, CHAINS, frames)
    blender_miss = []
    for f in frames:
        bpy.context.scene.frame_set(f)
        blender_miss.append([np.linalg.norm(rigs.f64(rig.pose.bones[t].tail) - _goal_of(rig, t)) for t in TIPS])
    report = pinvik.api.bake(rig, 1, 250, source="constraints", after="mute")
    ours = []
    for f in frames:
        bpy.context.scene.frame_set(f)
        ours.append([np.linalg.norm(rigs.f64(rig.pose.bones[t].tail) - _goal_of(rig, t)) for t in TIPS])
    blender_miss, ours = np.array(blender_miss), np.array(ours)
    reached = blender_miss <= 1e-3
    assert reached.all()  # the paths are reachable: Blender's IK gets there on every frame
    assert ours[reached].max() <= 1e-5 and report.residuals.max() <= 1e-5
    middle = rigs.heads_tails(rig, CHAINS, frames)[:, 1::2, 0] - live[:, 1::2, 0]  # knees and elbows
    print("Blender's own miss (m): max", blender_miss.max(), "; PinvIK's:", ours.max())
    print("knees and elbows from Blender's (m): max", np.linalg.norm(middle, axis=-1).max(),
          "median", np.median(np.linalg.norm(middle, axis=-1)))


def test_from_ik_constraints_and_solve_on_the_generated_rig():
    rig = rigs.rigify_rig()
    rigs.animate_rigify_limbs(rig, np.random.default_rng(9), frames=(1, 2))
    bpy.context.scene.frame_set(1)
    n, off = pinvik.targets.from_constraints(rig)
    assert n == 8 and sorted(off) == sorted(f"{tip}: IK.001 (muted)" for tip in TIPS)
    report = pinvik.api.solve(rig)  # the torso above (AVERAGE scale, constraints) no longer refuses it
    assert report.converged and set(report.bones) <= set(CHAINS)
    for tip in TIPS:
        for con in rig.pose.bones[tip].constraints:
            con.influence = 0.0  # Blender now shows PinvIK's pose alone
    bpy.context.view_layer.update()
    for tip in TIPS:
        assert np.linalg.norm(rigs.f64(rig.pose.bones[tip].tail) - _goal_of(rig, tip)) <= 1e-5, tip


def test_a_goal_that_follows_the_chain_is_refused_by_name():
    rig = rigs.rigify_rig()
    rigs.animate_rigify_limbs(rig, np.random.default_rng(11), frames=(1, 2))
    t = rig.pinvik.targets.add()
    t.bone, t.goal, t.goal_bone, t.chain_count = "MCH-shin_ik.L", rig, "ORG-foot.L", 2  # ORG-foot follows the shin
    t.constraint = "IK"  # stands in for the limb's acting IK constraint
    with pytest.raises(PinvikError, match="'ORG-foot.L' follows the bone '(thigh_ik|MCH-shin_ik).L'"):
        pinvik.api.solve(rig)


def test_fk_of_the_whole_generated_rig_matches_blender_with_its_constraints_muted():
    from pinvik import rig_model, rig_read
    rig = rigs.rigify_rig()
    for pb in rig.pose.bones:
        for con in pb.constraints:
            con.mute, con.influence = True, 0.0  # influence too: drivers set some mutes
    modes = {(b.inherit_scale, b.use_inherit_rotation, b.use_local_location) for b in rig.data.bones}
    assert {m for m, _, _ in modes} >= {'FULL', 'FIX_SHEAR', 'ALIGNED', 'AVERAGE', 'NONE'}
    rng = np.random.default_rng(13)
    for trial in range(3):
        rigs.random_pose(rig, rng, angle=0.5, location=0.05)
        for pb in rig.pose.bones:
            pb.scale = rng.uniform(0.7, 1.4, 3)
        bpy.context.view_layer.update()
        model = rig_read.read_rig(rig)
        fk = rig_model.build_skeleton(model).fk(model.basis)
        blender = rigs.pose_matrices(rig)
        worst = np.abs(fk - blender).max(axis=(1, 2))
        assert worst.max() <= 1e-5, model.names[int(worst.argmax())]


def test_the_buttons_read_solve_and_bake_the_generated_rig():
    rig = rigs.rigify_rig()
    rigs.animate_rigify_limbs(rig, np.random.default_rng(15), frames=(1, 20, 40))
    live = rigs.heads_tails(rig, CHAINS, range(1, 41))
    bpy.context.scene.frame_set(1)
    from pinvik import compat
    for b in rig.data.bones:  # Rigify leaves bones selected: Solve would take only their targets
        compat.select_bone(rig, b.name, False)
    assert bpy.ops.pinvik.targets_from_constraints() == {'FINISHED'}
    assert [t.enabled for t in rig.pinvik.targets].count(True) == 4
    compat.select_bone(rig, "torso", True)  # a selection with no effector in it: said so, nothing solved
    with pytest.raises(RuntimeError, match="None of the bones selected in 'rig' is the effector"):
        bpy.ops.pinvik.solve()
    compat.select_bone(rig, "torso", False)
    assert bpy.ops.pinvik.solve() == {'FINISHED'}
    assert all(t.residual <= 1e-5 for t in rig.pinvik.targets if t.enabled)
    assert bpy.ops.pinvik.bake(frame_start=1, frame_end=40, source='constraints', after='mute') == {'FINISHED'}
    gap = np.linalg.norm(rigs.heads_tails(rig, CHAINS, range(1, 41)) - live, axis=-1).max()
    assert gap <= 1e-4, gap


def test_the_command_line_bakes_the_generated_rig(tmp_path, capsys):
    import json
    from pinvik import cli
    rig = rigs.rigify_rig()
    rigs.animate_rigify_limbs(rig, np.random.default_rng(17), frames=(1, 30, 60))
    live = rigs.heads_tails(rig, CHAINS, range(1, 61))
    scene, out, report = tmp_path / "rigify.blend", tmp_path / "baked.blend", tmp_path / "report.json"
    bpy.ops.wm.save_as_mainfile(filepath=str(scene), copy=True)
    assert cli.main(["--armature", "rig", "--frames", "1-60", "--source", "constraints", "--output", str(out),
                     "--report", str(report)]) == 0
    assert "frames_not_converged: 0" in capsys.readouterr().out
    data = json.loads(report.read_text())
    assert len(data["targets"]) == 8 and np.array(data["residuals"]).max() <= 1e-5
    bpy.ops.wm.open_mainfile(filepath=str(out))
    gap = np.linalg.norm(rigs.heads_tails(bpy.data.objects["rig"], CHAINS, range(1, 61)) - live, axis=-1).max()
    assert gap <= 1e-4, gap


def test_the_fk_controls_solve_across_average_and_aligned_scale_as_blender_shows_them():
    from mathutils import Vector
    rig = rigs.rigify_rig()
    rig.pose.bones["upper_arm_parent.L"]["IK_FK"] = 1.0  # the arm in FK: ORG bones copy the FK controls
    rig.pose.bones["upper_arm_fk.L"].scale = (1.2, 1.2, 1.2)  # non-unit scale above the ALIGNED forearm
    rig.update_tag()
    bpy.context.view_layer.update()
    assert rig.data.bones["upper_arm_fk.L"].inherit_scale == 'AVERAGE'
    assert rig.data.bones["forearm_fk.L"].inherit_scale == 'ALIGNED'
    goal = rigs.empty("Goal", (0.0, 0.0, 0.0))
    goal.location = rig.matrix_world @ rig.pose.bones["forearm_fk.L"].tail + Vector((-0.1, -0.15, 0.1))
    t = rig.pinvik.targets.add()
    t.bone, t.goal, t.chain_count = "forearm_fk.L", goal, 2
    report = pinvik.api.solve(rig)
    bpy.context.view_layer.update()
    assert report.converged and report.bones == ["upper_arm_fk.L", "forearm_fk.L"]
    assert np.linalg.norm(rigs.f64(rig.matrix_world @ rig.pose.bones["forearm_fk.L"].tail) - rigs.f64(goal.location)) <= 1e-5
    assert np.linalg.norm(rigs.f64(rig.pose.bones["ORG-forearm.L"].tail - rig.pose.bones["forearm_fk.L"].tail)) <= 1e-5
    # The hand's FK control hangs from a bone with Copy Scale, which PinvIK does not model: refused by name.
    t.bone, t.chain_count = "hand_fk.L", 4
    with pytest.raises(PinvikError, match="'MCH-hand_fk.L' of 'rig' has the constraint 'Copy Scale'"):
        pinvik.api.solve(rig)
