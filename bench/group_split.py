"""What solving independent groups apart saves: the same sequences solved with Options(split_groups=True)
(the default: each group its own problem) and split_groups=False (every target in one system).

    .venv/bin/python bench/group_split.py

The rig: a root with K two-bone limbs (0.3 + 0.25 long, each hanging from its own point of the root in
its own rest direction), 1000 frames of goals traced by a smooth FK motion of each limb (so reachable),
and the same with one limb's goals pushed to 1.3x its reach on every frame (out of reach). Each row is
one pk.solve_sequence with default options but split_groups; the time is the best of three calls (one
when it takes over 0.5 s); the
residuals are per target, maxima over the frames.
"""
import time

import numpy as np
import pinvik_core as pk

from tree_solve import rotation  # bench/ is the script's directory, so on sys.path

FRAMES = 1000


def limbs(k, rng):
    """Skeleton with a root and k two-bone limbs; returns (skeleton, effectors, uppers, lengths)."""
    parents, rest, lengths = [-1], [np.eye(4)], [0.2]
    effectors, uppers = [], []
    for i in range(k):
        top = np.eye(4)
        top[:3, :3] = rotation(rng.normal(size=3))
        top[:3, 3] = [0.15 * np.cos(2 * np.pi * i / k), 0.0, 0.15 * np.sin(2 * np.pi * i / k)]
        low = top.copy()
        low[:3, :3] = top[:3, :3] @ rotation([0.4, 0.0, 0.0])  # a rest bend, so the limb can fold
        low[:3, 3] = top[:3, 3] + top[:3, 1] * 0.3
        uppers.append(len(parents))
        parents += [0, len(parents)]
        rest += [top, low]
        lengths += [0.3, 0.25]
        effectors.append(len(parents) - 1)
    return pk.Skeleton(parents, np.array(rest), np.array(lengths)), effectors, uppers, np.array(lengths)


def goal_paths(skel, effectors, uppers, lengths, rng):
    """(F, k, 3) tails of the limbs posed by smooth FK rotations."""
    n = skel.bone_count
    basis = np.tile(np.eye(4), (FRAMES, n, 1, 1))
    t = np.arange(FRAMES) / 24.0
    for u in uppers:
        for b, amp in ((u, 0.8), (u + 1, 1.0)):
            w, phase = rng.uniform(0.5, 1.5, 3), rng.uniform(0, 2 * np.pi, 3)
            for f in range(FRAMES):
                basis[f, b, :3, :3] = rotation(amp * np.sin(w * t[f] + phase) * [1.0, 0.3, 0.6])
    pose = skel.fk(basis)
    return np.stack([pose[:, e, :3, 3] + pose[:, e, :3, 1] * lengths[e] for e in effectors], axis=1)


def run(skel, effectors, goals, split):
    targets = [pk.Target(e, goals[0, i], chain=2) for i, e in enumerate(effectors)]
    options = pk.Options(split_groups=split)
    basis0 = np.tile(np.eye(4), (skel.bone_count, 1, 1))
    best, seq = np.inf, None
    for _ in range(3):
        t0 = time.perf_counter()
        seq = pk.solve_sequence(skel, basis0, targets, goals, None, options)
        best = min(best, time.perf_counter() - t0)
        if best > 0.5:  # a slow row once is enough
            break
    return best, seq


def main():
    rng = np.random.default_rng(7)
    print(f"two-bone limbs on one root, {FRAMES} frames, default options but split_groups")
    print(f"{'limbs':>5}  {'goals':<12} {'split':<6} {'ms':>8} {'us/frame':>9} {'iter/frame':>10} "
          f"{'max residual, reachable targets':>32} {'far target':>10}")
    for k in (2, 4, 8):
        skel, effectors, uppers, lengths = limbs(k, rng)
        goals = goal_paths(skel, effectors, uppers, lengths, rng)
        far = goals.copy()
        pose0 = skel.fk(np.tile(np.eye(4), (skel.bone_count, 1, 1)))
        root_head = pose0[uppers[0], :3, 3]
        reach = lengths[uppers[0]] + lengths[uppers[0] + 1]
        direction = far[:, 0] - root_head
        far[:, 0] = root_head + direction / np.linalg.norm(direction, axis=1, keepdims=True) * 1.3 * reach
        for label, g, others in (("reachable", goals, slice(None)), ("one far", far, slice(1, None))):
            for split in (True, False):
                seconds, seq = run(skel, effectors, g, split)
                res = seq.residuals
                far_res = f"{res[:, 0].max():.1e}" if label == "one far" else "-"
                print(f"{k:>5}  {label:<12} {str(split):<6} {1e3 * seconds:>8.2f} {1e6 * seconds / FRAMES:>9.1f} "
                      f"{seq.iterations.mean():>10.2f} {res[:, others].max():>32.1e} {far_res:>10}")


if __name__ == "__main__":
    main()
