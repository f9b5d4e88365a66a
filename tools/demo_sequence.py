"""`make demo` until the add-on can bake: a small body walks and reaches, solved in one native call.

The rig and its goals are built here in numpy (no files needed): a pelvis root, spine, head, two
arms and two legs in Blender's bone conventions; feet follow a walk-like path, hands reach in
circles, the head looks around. One `solve_sequence` call solves every frame.
"""
import sys
import time

import numpy as np
import pinvik_core as pk

FRAMES = 1000


def bone_rest(head, direction, roll_axis=(1.0, 0.0, 0.0)):
    """A rest matrix with local Y along `direction` and local X as near `roll_axis` as it can be."""
    y = np.asarray(direction, float) / np.linalg.norm(direction)
    if abs(np.dot(roll_axis, y)) > 0.9:  # arms run along X: roll about Z instead
        roll_axis = (0.0, 0.0, 1.0)
    x = np.asarray(roll_axis, float) - y * np.dot(roll_axis, y)
    x /= np.linalg.norm(x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, np.cross(x, y), head
    return m


def build_rig():
    """Returns names, parents, rest, lengths of a 15-bone body (metres, Z up, facing -Y)."""
    bones = []  # (name, parent, head, tail)

    def add(name, parent, head, tail):
        bones.append((name, parent, np.array(head, float), np.array(tail, float)))

    add("pelvis", None, (0, 0, 1.00), (0, 0, 1.10))
    add("spine", "pelvis", (0, 0, 1.10), (0, 0, 1.35))
    add("chest", "spine", (0, 0, 1.35), (0, 0, 1.55))
    add("head", "chest", (0, 0, 1.55), (0, 0, 1.80))
    for side, s in (("L", 1), ("R", -1)):
        add(f"upper_arm.{side}", "chest", (0.18 * s, 0, 1.50), (0.46 * s, 0, 1.50))
        add(f"forearm.{side}", f"upper_arm.{side}", (0.46 * s, 0, 1.50), (0.72 * s, -0.02, 1.50))
        add(f"hand.{side}", f"forearm.{side}", (0.72 * s, -0.02, 1.50), (0.80 * s, -0.02, 1.50))
        add(f"thigh.{side}", "pelvis", (0.10 * s, 0, 1.00), (0.10 * s, -0.02, 0.55))
        add(f"shin.{side}", f"thigh.{side}", (0.10 * s, -0.02, 0.55), (0.10 * s, 0.02, 0.10))
    names = [b[0] for b in bones]
    parents = np.array([-1 if p is None else names.index(p) for _, p, _, _ in bones])
    rest = np.array([bone_rest(h, t - h) for _, _, h, t in bones])
    lengths = np.array([np.linalg.norm(t - h) for _, _, h, t in bones])
    return names, parents, rest, lengths


def goal_paths(frames):
    """Goals per frame for: both feet (walk cycle), both hands (reaching circles), the head."""
    t = np.linspace(0.0, 4.0 * np.pi, frames)
    goals = []
    for s, phase in ((1, 0.0), (-1, np.pi)):  # feet: stride along -Y, lift during the swing half
        stride = 0.15 * np.sin(t + phase)
        lift = 0.08 * np.clip(np.cos(t + phase), 0.0, None)
        goals.append(np.stack([np.full_like(t, 0.10 * s), stride, 0.25 + lift], axis=1))
    for s, phase in ((1, 0.0), (-1, 1.5)):  # hands: circles in front of the chest
        goals.append(np.stack([0.35 * s + 0.08 * np.cos(1.3 * t + phase), -0.25 + 0.08 * np.sin(1.3 * t + phase),
                               1.30 + 0.08 * np.sin(0.7 * t)], axis=1))
    goals.append(np.stack([0.05 * np.sin(0.5 * t), -0.03 * np.ones_like(t), 1.79 + 0.0 * t], axis=1))
    return np.stack(goals, axis=1)  # (frames, 5, 3)


def main():
    names, parents, rest, lengths = build_rig()
    skel = pk.Skeleton(parents, rest, lengths)
    for knee in ("shin.L", "shin.R"):  # knees are hinges that bend one way
        skel.set_ik(names.index(knee), lock=(False, True, True), use_limit=(True, False, False),
                    min=(0.0, 0, 0), max=(2.6, 0, 0))
    for elbow in ("forearm.L", "forearm.R"):
        skel.set_ik(names.index(elbow), lock=(False, True, False), stiffness=(0, 0, 0.5))
    effectors = [("shin.L", 2), ("shin.R", 2), ("forearm.L", 2), ("forearm.R", 2), ("head", 3)]
    targets = [pk.Target(names.index(b), [0, 0, 0], chain=c) for b, c in effectors]
    positions = goal_paths(FRAMES)
    basis0 = np.tile(np.eye(4), (len(names), 1, 1))
    opt = pk.Options(method="dls", rest_weight=0.05)

    start = time.perf_counter()
    seq = pk.solve_sequence(skel, basis0, targets, positions, options=opt)
    seconds = time.perf_counter() - start

    res = seq.residuals
    print(f"PinvIK demo: {len(names)} bones, {len(targets)} targets, {FRAMES} frames, method {opt.method}")
    print(f"solved in {seconds * 1e3:.1f} ms ({seconds / FRAMES * 1e6:.1f} us per frame, "
          f"{FRAMES / seconds:,.0f} frames per second)")
    print(f"{'target':<12} {'median':>10} {'p99':>10} {'max':>10}  (residual, m)")
    for k, (bone, _) in enumerate(effectors):
        r = res[:, k]
        print(f"{bone:<12} {np.median(r):10.2e} {np.percentile(r, 99):10.2e} {r.max():10.2e}")
    print(f"iterations per frame: mean {seq.iterations.mean():.2f}, max {seq.iterations.max()}")
    print(f"frames converged: {int(seq.converged.sum())}/{FRAMES}")
    if not np.isfinite(seq.basis).all():
        print("error: non-finite pose", file=sys.stderr)
        return 1
    return 0 if seq.converged.all() else 1


if __name__ == "__main__":
    sys.exit(main())
