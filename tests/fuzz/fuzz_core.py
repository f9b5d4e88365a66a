"""Seeded fuzzing of pinvik_core's promises, each batch in its own process so a crash is counted.

    .venv/bin/python tests/fuzz/fuzz_core.py [--batches 40] [--cases 500] [--seed 0]   (make fuzz)

A batch draws random skeletons (trees, degenerate rests, zero-length bones, mirrored and scaled
bases), IK settings (locks, limits also away from zero, stiffness, stretch), targets (any bone, chain
and tail, far and near goals, rotations, zero weights) and options (every method, rest term,
restarts), plus malformed calls (wrong shapes and dtypes, NaN, huge magnitudes). For each well-formed
case it checks every promise of the core:
  - no crash (a dead batch is reported with the seed that reproduces it), no NaN or inf anywhere;
  - joint limits held and locked axes kept on every chain bone;
  - bones outside every chain bit-identical to the input;
  - the same input twice gives bit-identical output;
  - `converged` honest: every residual within tolerance when it says so, and the residuals are the
    distances FK of the result gives (recomputed here, not taken from the core);
  - the bases as keys (rotation_channels, basis_scales, frame_turns): finite, quaternions continuous;
and for a malformed call that it raises ValueError and nothing else.
Prints one line per failure and a last line "N passed, M failed" (cases); exits 1 on any failure.
"""
import argparse
import os
import subprocess
import sys

import numpy as np

METHODS = ("pinv", "dls", "lm", "analytic")


def random_rotation(rng):
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def affine(R, t):
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = R, t
    return m


def draw_skeleton(rng, n):
    parents = np.array([-1] + [int(rng.integers(-1, i)) if rng.random() < 0.2 else i - 1 for i in range(1, n)])
    lengths = np.where(rng.random(n) < 0.1, 0.0, rng.uniform(0.01, 2.0, n))
    rest = np.empty((n, 4, 4))
    for i in range(n):
        scale = rng.choice([1.0, rng.uniform(0.2, 3.0), 1e-3])
        origin = np.zeros(3) if rng.random() < 0.1 else rng.uniform(-2, 2, 3)
        rest[i] = affine(random_rotation(rng) * scale, origin)
    return parents, rest, lengths


def draw_ik(rng):
    lock = tuple(bool(v) for v in rng.random(3) < 0.15)
    use_limit = tuple(bool(v) for v in rng.random(3) < 0.35)
    lo = rng.uniform(-np.pi, 0, 3)
    hi = rng.uniform(0, np.pi, 3)
    away = rng.random(3) < 0.2  # limits that exclude zero (1.8..2.3 near a half turn, say)
    lo = np.where(away, rng.uniform(0.5, 2.5, 3), lo)
    hi = np.where(away, np.minimum(lo + rng.uniform(0, 0.8, 3), np.pi), hi)
    stiff = np.where(rng.random(3) < 0.2, rng.uniform(0, 0.99, 3), 0.0)
    stretch = float(rng.uniform(0, 1)) if rng.random() < 0.1 else 0.0
    return dict(lock=lock, use_limit=use_limit, min=lo, max=hi, stiffness=stiff, stretch=stretch)


def draw_basis(rng, n):
    basis = np.empty((n, 4, 4))
    for i in range(n):
        s = rng.choice([1.0, rng.uniform(0.5, 2.0)])
        scale = np.full(3, s) if rng.random() < 0.7 else rng.uniform(0.3, 2.0, 3)
        if rng.random() < 0.05:
            scale = -scale  # mirrored
        basis[i] = affine(random_rotation(rng) * scale, rng.uniform(-0.3, 0.3, 3) if rng.random() < 0.3 else 0)
    return basis


def chain_of(parents, bone, chain, use_tail):
    """The bones a target may turn, as the core counts them: its bone and its ancestors, `chain` of
    them (0: up to the root), less the bone itself when the target is its head."""
    out, b, count = [], bone, 0
    while b >= 0 and (chain == 0 or count < chain):
        if use_tail or b != bone:
            out.append(b)
        b, count = int(parents[b]), count + 1
    return out


INHERIT = ["FULL", "FIX_SHEAR", "ALIGNED", "AVERAGE", "NONE", "NONE_LEGACY"]


def draw_case(rng, pk):
    n = int(rng.integers(1, 12))
    parents, rest, lengths = draw_skeleton(rng, n)
    skel = pk.Skeleton(parents, rest, lengths)
    ik = {}
    for b in range(n):
        if rng.random() < 0.5:
            settings = draw_ik(rng)
            try:
                skel.set_ik(b, **settings)
                ik[b] = settings
            except ValueError:  # x and z limits with no swing below pi: refused, as promised
                pass
        if rng.random() < 0.3:  # Blender's other ways to inherit from the parent
            skel.set_inheritance(b, inherit_rotation=bool(rng.random() < 0.7), inherit_scale=str(rng.choice(INHERIT)),
                                 local_location=bool(rng.random() < 0.7))
    basis = draw_basis(rng, n)
    method = str(rng.choice(METHODS))
    targets = []
    for _ in range(int(rng.integers(1, 4))):
        bone = int(rng.integers(0, n))
        chain = 2 if method == "analytic" else int(rng.choice([0, 1, 2, 3]))
        far = rng.choice([1.0, 3.0, 50.0, 1e6])
        rotation = random_rotation(rng) if rng.random() < 0.25 and method != "analytic" else None
        targets.append(pk.Target(bone, rng.normal(size=3) * far, rotation=rotation,
                                 weight=float(rng.choice([1.0, 0.5, 0.0])), chain=chain,
                                 use_tail=bool(rng.random() < 0.8),
                                 pole=rng.normal(size=3) if method == "analytic" and rng.random() < 0.5 else None))
    opt = pk.Options(method=method, max_iterations=int(rng.choice([1, 10, 100])),
                     rest_weight=float(rng.choice([0.0, 0.0, 0.5])), restarts=int(rng.choice([0, 0, 2])),
                     seed=int(rng.integers(0, 100)), damping=float(rng.choice([1e-3, 0.0, 0.1])),
                     restart_budget=float(rng.choice([2e6, 2e6, 1e3, 0.0])))
    for t in targets:  # drawn last, so the cases drawn before priorities existed are still these
        t.priority = int(rng.choice([0, 0, 0, 1, -3]))
    return skel, parents, lengths, ik, basis, targets, opt


MODES = ("QUATERNION", "AXIS_ANGLE", "XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def rng_mode(i):
    """A rotation mode picked from a case's own numbers (the case stays reproducible from its seed)."""
    return MODES[i % len(MODES)]


def check_case(pk, case):
    """The promises for one well-formed case; returns a list of what broke."""
    skel, parents, lengths, ik, basis, targets, opt = case
    try:
        r = pk.solve(skel, basis, targets, opt)
    except ValueError as exc:  # refusals the generator cannot foresee: analytic chains that are not two
        # bones, a locked swing angle whose other swing limits leave no swing below pi, and a bone turning
        # in a non-uniform frame above one that drops scale (no exact derivative)
        refused = opt.method == "analytic" or "allow no swing below pi" in str(exc) or \
            "cannot differentiate exactly" in str(exc)
        return [] if refused else [f"ValueError on valid input: {exc}"]
    again = pk.solve(skel, basis, targets, opt)
    broken = []
    if not (np.array_equal(r.basis, again.basis) and np.array_equal(r.residuals, again.residuals)
            and r.iterations == again.iterations):
        broken.append("not deterministic")
    if not (np.isfinite(r.basis).all() and np.isfinite(r.residuals).all()
            and np.isfinite(r.rotation_residuals).all()):
        return broken + ["non-finite output"]
    moved = sorted({b for t in targets for b in chain_of(parents, t.bone, t.chain, t.use_tail)})
    still = [b for b in range(len(parents)) if b not in moved]
    if not np.array_equal(r.basis[still], basis[still]):
        broken.append(f"bones outside the chains changed: {[b for b in still if not np.array_equal(r.basis[b], basis[b])]}")
    before, after = pk.swing_twist(basis), pk.swing_twist(r.basis)
    for b in moved:
        s = ik.get(b)
        if s is None:
            continue
        for a in range(3):
            if s["use_limit"][a] and not s["lock"][a] and not (s["min"][a] - 1e-9 <= after[b, a] <= s["max"][a] + 1e-9):
                broken.append(f"bone {b} axis {a}: {after[b, a]:.6f} outside [{s['min'][a]:.6f}, {s['max'][a]:.6f}]")
            if s["lock"][a] and abs(after[b, a] - before[b, a]) > 1e-9 and abs(np.hypot(before[b, 0], before[b, 2]) - np.pi) > 1e-6:
                broken.append(f"bone {b} locked axis {a} moved {before[b, a]:.6f} -> {after[b, a]:.6f}")
    pose = skel.fk(r.basis)
    for i, t in enumerate(targets):
        m = pose[t.bone]
        point = m[:3, 3] + (m[:3, 1] * lengths[t.bone] if t.use_tail else 0.0)
        d = np.linalg.norm(point - t.position)
        if abs(d - r.residuals[i]) > 1e-9 * max(1.0, d):
            broken.append(f"target {i}: residual {r.residuals[i]:.3e} but FK gives {d:.3e}")
    counted = np.array([t.weight > 0 for t in targets])  # a target of weight 0 does not count
    turned = counted & np.array([t.rotation is not None and t.rotation_weight > 0 for t in targets])
    if r.iterations % 7 == 0:  # now and then the sequence path: solve() from its previous frame, to rounding
        positions = np.stack([[t.position for t in targets]] + [[t.position[::-1] for t in targets]] * 2)
        seq = pk.solve_sequence(skel, basis, targets, positions, None, opt)
        solver = pk.SequenceSolver(skel, basis, targets, opt)  # in pieces: one call's bits
        pieces = [solver.solve(positions[:1]), solver.solve(positions[1:])]
        if not (np.array_equal(np.concatenate([p.basis for p in pieces]), seq.basis)
                and np.array_equal(np.concatenate([p.residuals for p in pieces]), seq.residuals)):
            broken.append("SequenceSolver in pieces differs from one solve_sequence")
        def frame_targets(f):  # the targets with frame f's goals
            return [pk.Target(t.bone, positions[f, i], rotation=t.rotation, weight=t.weight,
                              rotation_weight=t.rotation_weight, chain=t.chain, use_tail=t.use_tail, pole=t.pole,
                              pole_angle=t.pole_angle, priority=t.priority) for i, t in enumerate(targets)]

        start = basis
        for f in range(len(positions)):
            frame = frame_targets(f)
            one = pk.solve(skel, start, frame, opt)
            apart = max(np.abs(seq.basis[f] - one.basis).max(), np.abs(seq.residuals[f] - one.residuals).max())
            size = max(1.0, np.abs(one.basis).max(), np.abs(one.residuals).max())
            # Starts rounding apart converge rounding apart. Where targets miss, the best reach is often
            # a family of poses, and which of them a solve stops at (or which restart wins) is as
            # sensitive as a stall test: the same targets miss, but the poses may differ. With the rest
            # objective on, its stop test (a gain below 0.1%) may stop a step of it apart; analytic's
            # closed form picks the nearer of a limb's two bends, which can be a tie (seen 1.5 apart).
            close = 1e-8 if opt.rest_weight == 0 else 1e-2
            if opt.method == "analytic":
                close = np.inf
            # A residual within rounding of its tolerance may fall on either side of it.
            edge = (np.abs(one.residuals - opt.tolerance) <= 1e-8 * size) | \
                (np.abs(one.rotation_residuals - opt.rotation_tolerance) <= 1e-8 * size)
            flipped = (np.asarray(seq.target_converged[f]) != np.asarray(one.target_converged)) & ~edge
            if one.converged and not apart <= close * size or flipped.any():
                broken.append(f"solve_sequence frame {f} differs from solve() by {apart:.3g}")
                break
            start = seq.basis[f]
        # Without warm starts every frame is solve() from the sequence's basis, bit for bit, also in
        # blocks of frames side by side.
        opt.warm_start, opt.threads = False, 2
        cold = pk.solve_sequence(skel, basis, targets, positions, None, opt)
        opt.warm_start, opt.threads = True, 0
        for f in range(len(positions)):
            frame = frame_targets(f)
            one = pk.solve(skel, basis, frame, opt)
            if not (np.array_equal(cold.basis[f], one.basis) and np.array_equal(cold.residuals[f], one.residuals)):
                broken.append(f"solve_sequence without warm starts, frame {f}, differs from solve() of it alone")
                break
    # The bases become keys: finite channel values in any rotation mode, sign-continuous quaternions.
    mode = str(rng_mode(r.iterations))
    both = np.stack([basis, r.basis])
    values = pk.rotation_channels(both, None, mode)
    if values.shape != (2, len(parents), 3 if len(mode) == 3 else 4) or not np.isfinite(values).all() \
            or not (np.isfinite(pk.basis_scales(both)).all() and np.isfinite(pk.frame_turns(both)).all()):
        broken.append(f"rotation_channels/basis_scales/frame_turns gave {values.shape} or non-finite values ({mode})")
    elif mode == "QUATERNION" and np.any(np.einsum("bi,bi->b", values[0], values[1]) < -1e-12):
        broken.append("quaternions not sign-continuous across frames")
    if r.converged and (np.any(r.residuals[counted] > opt.tolerance)
                        or np.any(r.rotation_residuals[turned] > opt.rotation_tolerance)):
        broken.append(f"converged with residuals {r.residuals[counted].max():.3e}, "
                      f"{r.rotation_residuals[turned].max(initial=0):.3e}")
    return broken


def malformed_calls(rng, pk):
    """Calls that must raise ValueError (and nothing else, never crash)."""
    n = int(rng.integers(1, 5))
    parents, rest, lengths = draw_skeleton(rng, n)
    skel = pk.Skeleton(parents, rest, lengths)
    basis = draw_basis(rng, n)
    bad = [np.nan, np.inf, 1e300, -1e200]
    calls = [
        lambda: pk.Skeleton(parents[:-1] if n > 1 else [0], rest, lengths),
        lambda: pk.Skeleton(parents, rest[..., :3], lengths),
        lambda: pk.Skeleton(parents, rest, np.full(n, rng.choice(bad))),
        lambda: pk.solve(skel, basis[:, :3], [pk.Target(0, [1, 0, 0])]),
        lambda: pk.solve(skel, basis.astype(np.float32)[:-1] if n > 1 else basis[:0], [pk.Target(0, [1, 0, 0])]),
        lambda: pk.solve(skel, basis, [pk.Target(n, [1, 0, 0])]),
        lambda: pk.solve(skel, basis, [pk.Target(0, [rng.choice(bad), 0, 0])]),
        lambda: pk.solve(skel, basis * rng.choice([1e200, np.nan]), [pk.Target(0, [1, 0, 0])]),
        lambda: pk.solve(skel, basis, []),
        lambda: pk.solve(skel, basis, [pk.Target(0, [1, 0, 0], rotation=np.ones((3, 3)))]),
        lambda: pk.solve(skel, basis, [pk.Target(0, [1, 0, 0])], pk.Options(max_iterations=-1)),
        lambda: pk.solve(skel, basis, [pk.Target(0, [1, 0, 0])], pk.Options(tolerance=float(rng.choice([np.nan, np.inf, 0.0, -1.0])))),
        lambda: pk.solve_sequence(skel, basis, [pk.Target(0, [0, 0, 0])], np.zeros((3, 2, 3))),
        lambda: pk.solve_sequence(skel, basis, [pk.Target(0, [0, 0, 0])], np.full((2, 1, 3), rng.choice(bad))),
        lambda: skel.set_ik(0, use_limit=(True, False, False), min=(1.0, 0, 0), max=(0.5, 0, 0)),
        lambda: skel.set_ik(0, stiffness=(1.0, 0, 0)),
        lambda: skel.set_inheritance(0, inherit_scale="HALF"),
        lambda: skel.set_inheritance(n, inherit_scale="NONE"),
        lambda: skel.fk(np.zeros((n + 1, 4, 4))),
        lambda: pk.rotation_channels(basis[None], None, "EULER"),
        lambda: pk.rotation_channels(basis[None], [n], "XYZ"),
        lambda: pk.basis_scales(basis[None] * rng.choice([np.nan, np.inf])),
        lambda: pk.frame_turns(basis),
    ]
    broken = []
    for i in rng.permutation(len(calls))[:4]:
        try:
            calls[i]()
            broken.append(f"malformed call {i} was accepted")
        except ValueError:
            pass
        except Exception as exc:  # noqa: BLE001 - anything but ValueError breaks the promise
            broken.append(f"malformed call {i} raised {type(exc).__name__}: {exc}")
    return broken


def worker(seed, cases):
    import pinvik_core as pk
    failed = 0
    for c in range(cases):
        rng = np.random.default_rng([seed, c])
        broken = malformed_calls(rng, pk) if c % 5 == 4 else check_case(pk, draw_case(rng, pk))
        for b in broken:
            print(f"FAIL seed={seed} case={c}: {b}", flush=True)
        failed += bool(broken)
    print(f"WORKER {cases - failed} {failed}", flush=True)


def run(batches, cases, seed, timeout=600):
    """Each batch in a subprocess; returns (cases passed, cases failed, failure lines)."""
    passed = failed = 0
    lines = []
    for b in range(batches):
        s = seed + b
        p = subprocess.run([sys.executable, os.path.abspath(__file__), "--worker", str(s), "--cases", str(cases)],
                           capture_output=True, text=True, timeout=timeout)
        out = p.stdout.splitlines()
        lines += [line for line in out if line.startswith("FAIL")]
        done = [line for line in out if line.startswith("WORKER")]
        if p.returncode != 0 or not done:
            last = max([int(line.split("case=")[1].split(":")[0]) for line in lines if f"seed={s} " in line] + [-1])
            lines.append(f"FAIL seed={s}: the batch died (exit {p.returncode}) after case {last}; "
                         f"{p.stderr.strip().splitlines()[-1] if p.stderr.strip() else 'no message'}")
            failed += cases
            continue
        ok, bad = map(int, done[0].split()[1:])
        passed, failed = passed + ok, failed + bad
    return passed, failed, lines


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, default=40)
    ap.add_argument("--cases", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--worker", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker is not None:
        worker(args.worker, args.cases)
        return 0
    passed, failed, lines = run(args.batches, args.cases, args.seed)
    for line in lines:
        print(line)
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
