"""The native core on a large tree: 300 bones, limits on every bone, 40 leaf targets with rotation goals.

    .venv/bin/python bench/tree_solve.py

The reliability sweep's slow case: such a tree took 3.3 s (dls) and 10 s (pinv) with the defaults. The
tree is seeded random (each bone's parent drawn among the earlier ones, its rest turned at random at its
parent's tail, 0.3 long), every bone limited to [-1, 1] rad on each axis, the goals the leaf tails and
orientations of either a random pose inside the limits ("reachable") or that pose pushed off by 0.5 per
axis and a random rotation ("out of reach": no target converges, so the first run and every restart
the budget allows run to their end). Each row is one pk.solve with default options but the method; the
time is the best of three calls.
"""
import time

import numpy as np
import pinvik_core as pk


def rotation(v):
    """The rotation by the axis-angle vector v (Rodrigues)."""
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.eye(3)
    k = np.asarray(v) / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def tree(rng, n=300, length=0.3):
    parents = [-1] + [int(rng.integers(0, i)) for i in range(1, n)]
    rest = np.zeros((n, 4, 4))
    for i, p in enumerate(parents):
        rest[i] = np.eye(4)
        if p >= 0:
            rest[i][:3, :3] = rest[p][:3, :3] @ rotation(rng.normal(size=3) * 0.5)
            rest[i][:3, 3] = rest[p][:3, 3] + rest[p][:3, 1] * length
    skeleton = pk.Skeleton(parents, rest, np.full(n, length))
    for i in range(n):
        skeleton.set_ik(i, use_limit=(True, True, True), min=(-1, -1, -1), max=(1, 1, 1))
    return skeleton, parents, length


def targets(rng, skeleton, parents, length, count=40, reachable=True):
    n = len(parents)
    leaves = [b for b in range(n) if b not in set(parents)][:count]
    pose = np.tile(np.eye(4), (n, 1, 1))
    for i in range(n):
        pose[i][:3, :3] = rotation(rng.uniform(-0.6, 0.6, 3))
    P = skeleton.fk(pose)
    out = []
    for b in leaves:
        tail = P[b][:3, 3] + P[b][:3, 1] * length
        if reachable:
            out.append(pk.Target(b, tail, rotation=P[b][:3, :3]))
        else:
            out.append(pk.Target(b, tail + rng.normal(size=3) * 0.5, rotation=rotation(rng.normal(size=3))))
    return out


def main():
    rng = np.random.default_rng(1)
    skeleton, parents, length = tree(rng)
    basis = np.tile(np.eye(4), (skeleton.bone_count, 1, 1))
    cases = {"reachable": targets(rng, skeleton, parents, length, reachable=True),
             "out of reach": targets(rng, skeleton, parents, length, reachable=False)}
    print(f"{skeleton.bone_count} bones, {len(cases['reachable'])} rotation targets, limits on every bone")
    print(f"{'goals':14s} {'method':6s} {'seconds':>8s} {'iterations':>10s} {'ms/iter':>8s} "
          f"{'converged':>9s} {'max residual':>12s}")
    for name, tg in cases.items():
        for method in ("dls", "lm", "pinv"):
            options = pk.Options(method=method)
            best = float("inf")
            for _ in range(3):
                start = time.perf_counter()
                r = pk.solve(skeleton, basis, tg, options)
                best = min(best, time.perf_counter() - start)
            print(f"{name:14s} {method:6s} {best:8.3f} {r.iterations:10d} {best / r.iterations * 1e3:8.2f} "
                  f"{sum(r.target_converged):5d}/{len(tg):<3d} {max(r.residuals):12.2e}")


if __name__ == "__main__":
    main()
