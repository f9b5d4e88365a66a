"""solve and solve_sequence through the bindings: shapes, round trips, errors, guarantees."""
import pickle

import numpy as np
import pinvik_core as pk
import pytest

from conftest import chain_rig, numpy_fk, random_rotation, tail

METHODS = ["pinv", "dls", "lm"]


def identity(n):
    return np.tile(np.eye(4), (n, 1, 1))


def random_goal(rng, parents, rest, lengths, bone):
    basis = identity(len(parents))
    for b in basis:
        b[:3, :3] = random_rotation(rng)
    pose = numpy_fk(parents, rest, basis)
    return tail(pose, lengths, bone), pose[bone, :3, :3]


@pytest.mark.parametrize("method", METHODS)
def test_solve_reaches_goal_in_numpy_fk(method, rng):
    parents, rest, lengths = chain_rig(5, seed=7)
    skel = pk.Skeleton(parents, rest, lengths)
    goal, goal_rot = random_goal(rng, parents, rest, lengths, 4)
    r = pk.solve(skel, identity(5), [pk.Target(4, goal, rotation=goal_rot)], pk.Options(method=method))
    assert r.converged
    assert r.basis.shape == (5, 4, 4) and r.residuals.shape == (1,) and r.rotation_residuals.shape == (1,)
    pose = numpy_fk(parents, rest, r.basis)
    reached = np.linalg.norm(tail(pose, lengths, 4) - goal)
    assert reached <= 1e-5 and reached == pytest.approx(r.residuals[0], abs=1e-12)
    cos = (np.trace(goal_rot @ pose[4, :3, :3].T) - 1) / 2
    assert np.arccos(np.clip(cos, -1, 1)) <= 1e-5 + 1e-7
    assert 0 < r.iterations <= 100


def test_analytic_two_bone(rng):
    parents, rest, lengths = chain_rig(2, seed=2)
    skel = pk.Skeleton(parents, rest, lengths)
    goal, _ = random_goal(rng, parents, rest, lengths, 1)
    r = pk.solve(skel, identity(2), [pk.Target(1, goal, chain=2)], pk.Options(method="analytic"))
    assert r.converged and r.iterations == 1 and r.residuals[0] <= 1e-9
    with pytest.raises(ValueError, match="two-bone"):
        pk.solve(skel, identity(2), [pk.Target(1, goal, chain=1)], pk.Options(method="analytic"))


def test_location_scale_and_untouched_bones_are_kept(rng):
    parents = np.array([-1, 0, 1, 0])  # bone 3 branches off the root, outside the chain of bone 2
    _, rest, lengths = chain_rig(4, seed=4)
    rest[3] = rest[1]
    skel = pk.Skeleton(parents, rest, lengths)
    basis = identity(4)
    for b in basis:
        b[:3, :3] = random_rotation(rng) @ np.diag(rng.uniform(0.5, 1.5, 3))
        b[:3, 3] = rng.normal(size=3) * 0.1
    goal = tail(numpy_fk(parents, rest, basis), lengths, 2) + [0.2, 0.1, -0.1]
    r = pk.solve(skel, basis, [pk.Target(2, goal, chain=2)])
    assert r.converged
    assert np.array_equal(r.basis[3], basis[3]) and np.array_equal(r.basis[0], basis[0])
    np.testing.assert_array_equal(r.basis[:, :3, 3], basis[:, :3, 3])
    np.testing.assert_array_equal(r.basis[:, 3], basis[:, 3])
    np.testing.assert_allclose(np.linalg.norm(r.basis[:, :3, :3], axis=1),
                               np.linalg.norm(basis[:, :3, :3], axis=1), rtol=1e-12)


def test_unreachable_is_finite_and_not_converged():
    parents, rest, lengths = chain_rig(3, seed=5)
    skel = pk.Skeleton(parents, rest, lengths)
    for method in METHODS:
        r = pk.solve(skel, identity(3), [pk.Target(2, [100.0, 0, 0])], pk.Options(method=method))
        assert not r.converged
        assert np.isfinite(r.basis).all() and np.isfinite(r.residuals).all()
        root = rest[0, :3, 3]
        assert r.residuals[0] == pytest.approx(np.linalg.norm([100.0, 0, 0] - root) - lengths.sum(), rel=1e-3)


@pytest.mark.parametrize("settings", ["head_of_root", "all_locked", "all_locked_rest"])
@pytest.mark.parametrize("method", METHODS)
def test_nothing_to_move_returns_the_start(method, settings):
    """The fuzz sweep's segfault: targets that leave no degree of freedom (Use Tail off on a root
    bone; every chain bone IK-locked, with or without the rest term)."""
    s = pk.Skeleton([-1], np.eye(4)[None], [1.0])
    if settings != "head_of_root":
        s.set_ik(0, lock=(True, True, True))
    t = pk.Target(0, [1, 2, 3], use_tail=settings != "head_of_root")
    r = pk.solve(s, np.eye(4)[None], [t], pk.Options(method=method, restarts=2,
                                                       rest_weight=0.5 if settings.endswith("rest") else 0.0))
    assert not r.converged and r.iterations == 0
    assert np.array_equal(r.basis, np.eye(4)[None]) and np.isfinite(r.residuals).all()

def test_limits_hold(rng):
    parents, rest, lengths = chain_rig(4, seed=6)
    skel = pk.Skeleton(parents, rest, lengths)
    for b in range(4):
        skel.set_ik(b, use_limit=(True, True, True), min=(-0.3, -0.2, -0.4), max=(0.2, 0.1, 0.3))
    for method in METHODS:
        goal, _ = random_goal(rng, parents, rest, lengths, 3)
        r = pk.solve(skel, identity(4), [pk.Target(3, goal)], pk.Options(method=method))
        angles = pk.swing_twist(r.basis)
        assert (angles >= np.array([-0.3, -0.2, -0.4]) - 1e-9).all()
        assert (angles <= np.array([0.2, 0.1, 0.3]) + 1e-9).all()


@pytest.mark.parametrize("method", METHODS)
def test_sequence_matches_solve_frame_by_frame(method):
    parents, rest, lengths = chain_rig(4, seed=8)
    skel = pk.Skeleton(parents, rest, lengths)
    start = tail(numpy_fk(parents, rest, identity(4)), lengths, 3)
    frames = 12
    positions = np.array([[start + 0.3 * np.array([np.sin(f / 3), np.cos(f / 4) - 1, 0.1 * f / frames])]
                          for f in range(frames)])
    targets = [pk.Target(3, start)]
    opt = pk.Options(method=method)
    s = pk.solve_sequence(skel, identity(4), targets, positions, options=opt)
    assert s.basis.shape == (frames, 4, 4, 4) and s.residuals.shape == (frames, 1)
    assert s.iterations.shape == (frames,) and s.converged.dtype == bool
    basis = identity(4)
    for f in range(frames):  # solve() from the sequence's previous frame, to rounding
        r = pk.solve(skel, basis, [pk.Target(3, positions[f, 0])], opt)
        np.testing.assert_allclose(s.basis[f], r.basis, rtol=0, atol=1e-9)
        np.testing.assert_allclose(s.residuals[f], r.residuals, rtol=0, atol=1e-9)
        assert r.converged == s.converged[f]
        basis = s.basis[f]
    assert s.converged.all()


def test_sequence_solver_pieces_give_one_calls_bits():
    parents, rest, lengths = chain_rig(5, seed=12)
    skel = pk.Skeleton(parents, rest, lengths)
    start = tail(numpy_fk(parents, rest, identity(5)), lengths, 4)
    positions = np.array([[start + 0.4 * np.array([np.sin(f / 4), np.cos(f / 5) - 1, 0.02 * f])] for f in range(30)])
    targets = [pk.Target(4, start, rotation=np.eye(3))]
    rotations = np.array([[np.eye(3)]] * 30)
    one = pk.solve_sequence(skel, identity(5), targets, positions, rotations)
    solver = pk.SequenceSolver(skel, identity(5), targets)
    parts = [solver.solve(positions[a:b], rotations[a:b]) for a, b in ((0, 11), (11, 12))]
    bad = positions[12:14].copy()
    bad[1, 0, 2] = np.nan  # refused before its first frame: the solver goes on as if it had not been called
    with pytest.raises(ValueError, match=r"positions\[1, 0\]"):
        solver.solve(bad, rotations[12:14])
    assert solver.frames_done == 12
    parts.append(solver.solve(positions[12:30], rotations[12:30]))
    assert solver.frames_done == 30
    assert np.array_equal(np.concatenate([p.basis for p in parts]), one.basis)
    assert np.array_equal(np.concatenate([p.residuals for p in parts]), one.residuals)
    assert np.array_equal(np.concatenate([p.iterations for p in parts]), one.iterations)
    with pytest.raises(ValueError, match=r"positions must have shape \(frames, 1, 3\)"):
        solver.solve(np.zeros((3, 2, 3)))
    tracking = pk.SequenceSolver(skel, identity(5), targets)
    tracking.track_turns([4, 3, 2], [1, -1, 0])
    turns = np.concatenate([tracking.solve(positions[a:b], rotations[a:b]).turns for a, b in ((0, 12), (12, 30))])
    assert turns.shape == (30, 3) and (turns[0] == 0).all() and turns.max() > 0.05
    np.testing.assert_allclose(turns[1:], skel.frame_turns(one.basis, [4, 3, 2], [1, -1, 0]), rtol=0, atol=1e-7)
    assert one.turns.shape == (30, 0)
    with pytest.raises(ValueError, match=r"bones\[1\] = 9"):
        tracking.track_turns([4, 9], [1, 1])
    with pytest.raises(ValueError, match=r"anchors\[0\] = -2"):
        tracking.track_turns([4], [-2])
    with pytest.raises(ValueError, match=r"targets\[0\]\.bone"):
        pk.SequenceSolver(skel, identity(5), [pk.Target(9, start)])


def test_sequence_solver_writes_bases_into_out():
    """A piece solved into `out` writes there exactly the bases it would return, and refuses an `out`
    that cannot hold them, naming it, before anything is solved."""
    parents, rest, lengths = chain_rig(5, seed=12)
    skel = pk.Skeleton(parents, rest, lengths)
    start = tail(numpy_fk(parents, rest, identity(5)), lengths, 4)
    positions = np.array([[start + 0.4 * np.array([np.sin(f / 4), np.cos(f / 5) - 1, 0.02 * f])] for f in range(20)])
    targets = [pk.Target(4, start)]
    one = pk.solve_sequence(skel, identity(5), targets, positions)
    solver = pk.SequenceSolver(skel, identity(5), targets)
    out = np.full((20, 5, 4, 4), np.nan)
    first = solver.solve(positions[:8], out=out[:8])
    assert first.basis is not None and np.shares_memory(first.basis, out)
    for bad, why in ((np.zeros((12, 5, 4, 4), np.float32), "float32"), (np.zeros((11, 5, 4, 4)), r"\(11, 5, 4, 4\)"),
                     (np.zeros((12, 5, 4, 4, 2))[..., 0], "not C-contiguous"), ([0.0] * 12, "out must be"),
                     (np.zeros((12, 5, 4, 4), ">f8"), ">f8")):
        with pytest.raises(ValueError, match=r"out must be a writeable, aligned, C-contiguous float64 array of shape "
                                             r"\(12, 5, 4, 4\)") as err:
            solver.solve(positions[8:], out=bad)
        assert err.match(why)
    read_only = np.zeros((12, 5, 4, 4))
    read_only.setflags(write=False)
    with pytest.raises(ValueError, match="read-only"):
        solver.solve(positions[8:], out=read_only)
    assert solver.frames_done == 8
    rest_of = solver.solve(positions[8:], out=out[8:])
    assert np.array_equal(out, one.basis)
    assert np.array_equal(np.concatenate([first.residuals, rest_of.residuals]), one.residuals)
    unaligned = np.frombuffer(bytearray(12 * 5 * 16 * 8 + 1), np.float64, offset=1).reshape(12, 5, 4, 4)
    with pytest.raises(ValueError, match="unaligned"):
        pk.SequenceSolver(skel, identity(5), targets).solve(positions[8:], out=unaligned)
    unpickled = pickle.loads(pickle.dumps(np.zeros((20, 5, 4, 4))))  # float64 by an equal, not the same, dtype
    assert pk.SequenceSolver(skel, identity(5), targets).solve(positions, out=unpickled).basis is unpickled
    assert np.array_equal(unpickled, one.basis)


def test_sequence_solver_out_with_poses_turns_and_groups():
    """Two limbs (two groups), per-frame poses and tracked turns: a piece solved into `out` gives the
    bases, turns and residuals of one call."""
    parents = [-1, 0, 1, 0, 3]
    rest = identity(5)
    for b, offset in ((1, [0.2, 0, 0]), (2, [0, 1, 0]), (3, [-0.2, 0, 0]), (4, [0, 1, 0])):
        rest[b, :3, 3] = offset
    lengths = [1.0] * 5
    skel = pk.Skeleton(parents, rest, lengths)
    pose = numpy_fk(parents, rest, identity(5))
    goals = [tail(pose, lengths, 2), tail(pose, lengths, 4)]
    frames = 16
    positions = np.array([[goals[0] + [0.3 * np.sin(f / 3), -0.2, 0], goals[1] + [0, -0.3, 0.2 * np.cos(f / 4)]]
                          for f in range(frames)])
    poses = np.tile(identity(5), (frames, 1, 1, 1))
    for f in range(frames):
        poses[f, 0, :3, 3] = [0.01 * f, 0, 0]
    targets = [pk.Target(2, goals[0], chain=2), pk.Target(4, goals[1], chain=2)]
    one = pk.SequenceSolver(skel, identity(5), targets)
    one.track_turns([1, 2, 3, 4], [-1, 1, -1, 3])
    whole = one.solve(positions, poses=poses)
    pieces = pk.SequenceSolver(skel, identity(5), targets)
    pieces.track_turns([1, 2, 3, 4], [-1, 1, -1, 3])
    out = np.empty((frames, 5, 4, 4))
    parts = [pieces.solve(positions[a:b], poses=poses[a:b], out=out[a:b]) for a, b in ((0, 5), (5, frames))]
    assert np.array_equal(out, whole.basis)
    assert np.array_equal(np.concatenate([p.turns for p in parts]), whole.turns)
    assert np.array_equal(np.concatenate([p.residuals for p in parts]), whole.residuals)
    assert whole.converged.all() and whole.turns.max() > 0.01


def test_sequence_rotations_apply_to_rotation_targets(rng):
    parents, rest, lengths = chain_rig(5, seed=9)
    skel = pk.Skeleton(parents, rest, lengths)
    goals = [random_goal(rng, parents, rest, lengths, 4) for _ in range(3)]
    positions = np.array([[g[0]] for g in goals])
    rotations = np.array([[g[1]] for g in goals])
    s = pk.solve_sequence(skel, identity(5), [pk.Target(4, goals[0][0], rotation=np.eye(3))], positions, rotations)
    assert s.converged.all() and (s.rotation_residuals <= 1e-5).all()
    with pytest.raises(ValueError, match=r"rotations must have shape \(3, 1, 3, 3\)"):
        pk.solve_sequence(skel, identity(5), [pk.Target(4, goals[0][0])], positions, rotations[:2])


def test_sequence_poses_move_the_bones_no_target_moves(rng):
    parents, rest, lengths = chain_rig(4, seed=10)
    skel = pk.Skeleton(parents, rest, lengths)
    frames = 6
    poses = np.tile(identity(4), (frames, 1, 1, 1))
    for f in range(frames):  # the root swings; bones 1-3 are the chain (chain=3 from bone 3)
        poses[f, 0, :3, :3] = random_rotation(rng) if f else np.eye(3)
    start = tail(numpy_fk(parents, rest, identity(4)), lengths, 3)
    positions = np.array([[start + [0.1, 0.0, -0.05]]] * frames)
    s = pk.solve_sequence(skel, identity(4), [pk.Target(3, start, chain=3)], positions, poses=poses)
    assert s.converged.all()
    np.testing.assert_array_equal(s.basis[:, 0], poses[:, 0])
    for f in range(frames):  # the chain reached the goal on the moved root
        assert np.linalg.norm(tail(numpy_fk(parents, rest, s.basis[f]), lengths, 3) - positions[f, 0]) <= 1e-5
    with pytest.raises(ValueError, match=r"poses must have shape \(6, 4, 4, 4\)"):
        pk.solve_sequence(skel, identity(4), [pk.Target(3, start, chain=3)], positions, poses=poses[:2])


def test_sequence_basis_is_a_read_only_view_that_outlives_the_result(rng):
    import gc
    parents, rest, lengths = chain_rig(4, seed=11)
    skel = pk.Skeleton(parents, rest, lengths)
    start = tail(numpy_fk(parents, rest, identity(4)), lengths, 3)
    positions = np.array([[start + [0.05 * f, 0.0, -0.03 * f]] for f in range(5)])
    s = pk.solve_sequence(skel, identity(4), [pk.Target(3, start, chain=3)], positions)
    copy = np.array(s.basis)
    view = s.basis
    del s
    gc.collect()
    np.testing.assert_array_equal(view, copy)  # the solver's memory, still alive
    for f in range(5):  # frame- and bone-major, each matrix row-major as Blender's
        assert np.linalg.norm(tail(numpy_fk(parents, rest, view[f]), lengths, 3) - positions[f, 0]) <= 1e-5
    with pytest.raises(ValueError, match="read-only"):
        view[0, 0, 0, 0] = 1.0


def test_determinism_bit_identical():
    parents, rest, lengths = chain_rig(6, seed=10)
    skel = pk.Skeleton(parents, rest, lengths)
    opt = pk.Options(method="dls", restarts=3, seed=42, max_iterations=20)
    targets = [pk.Target(5, [0.3, 1.0, -0.2], rotation=np.eye(3))]
    a = pk.solve(skel, identity(6), targets, opt)
    b = pk.solve(skel, identity(6), targets, opt)
    assert a.basis.tobytes() == b.basis.tobytes() and a.iterations == b.iterations


@pytest.mark.parametrize("call, text", [
    (lambda s, b: pk.solve(s, b[:2], [pk.Target(2, [0, 0, 0])]), r"basis must have shape \(3, 4, 4\)"),
    (lambda s, b: pk.solve(s, b, [pk.Target(7, [0, 0, 0])]), r"targets\[0\]\.bone = 7"),
    (lambda s, b: pk.solve(s, b, [pk.Target(2, [0, np.nan, 0])]), r"targets\[0\]\.position"),
    (lambda s, b: pk.solve(s, b, [pk.Target(2, [0, 0, 0], rotation=np.ones((3, 3)))]), r"targets\[0\]\.rotation"),
    (lambda s, b: pk.solve(s, b, []), "targets is empty"),
    (lambda s, b: pk.solve(s, b, [1, 2]), "targets must be a list"),
    (lambda s, b: pk.solve(s, b, [pk.Target(2, [0, 0, 0], weight=-1)]), r"targets\[0\]\.weight"),
    (lambda s, b: pk.Target(2, [0, 0]), r"position must have shape \(3,\)"),
    (lambda s, b: pk.Options(method="newton"), "method must be one of"),
    (lambda s, b: pk.solve(s, b, [pk.Target(2, [0, 0, 0])], pk.Options(tolerance=0)), "options.tolerance"),
    (lambda s, b: pk.solve(s, b, [pk.Target(2, [0, 0, 0])], pk.Options(restart_budget=-1)), "options.restart_budget"),
    (lambda s, b: pk.solve_sequence(s, b, [pk.Target(2, [0, 0, 0])], np.zeros((4, 2, 3))),
     r"positions must have shape \(frames, 1, 3\)"),
    (lambda s, b: pk.solve_sequence(s, b, [pk.Target(2, [0, 0, 0])], np.full((4, 1, 3), np.inf)),
     r"positions\[0, 0\]"),
])
def test_bad_input_names_argument(call, text):
    skel = pk.Skeleton(*chain_rig(3))
    with pytest.raises(ValueError, match=text):
        call(skel, identity(3))


def test_target_and_options_properties():
    t = pk.Target(1, [1, 2, 3], chain=2, use_tail=False, pole=[0, 0, 1], pole_angle=0.5)
    assert t.bone == 1 and t.chain == 2 and not t.use_tail and t.rotation is None
    np.testing.assert_array_equal(t.position, [1, 2, 3])
    np.testing.assert_array_equal(t.pole, [0, 0, 1])
    t.rotation = np.eye(3)
    np.testing.assert_array_equal(t.rotation, np.eye(3))
    o = pk.Options(method="lm", max_iterations=7, restart_budget=5e5)
    assert o.method == "lm" and o.max_iterations == 7 and o.restart_budget == 5e5
    o.method = "pinv"
    assert o.method == "pinv"


def test_independent_groups_and_per_target_convergence():
    """Two chains off one root: an unreachable goal on one leaves the other as it is solved alone."""
    parents = np.array([-1, 0, 1, 0, 3])
    rest = np.tile(np.eye(4), (5, 1, 1))
    rest[1, :3, 3], rest[2, :3, 3] = [0.1, 1, 0], [0.1, 2, 0]
    rest[3, :3, 3], rest[4, :3, 3] = [-0.1, 1, 0], [-0.1, 2, 0]
    skel = pk.Skeleton(parents, rest, np.ones(5))
    near, far = pk.Target(2, [1.0, 2.0, 0.5], chain=2), pk.Target(4, [30.0, 0, 0], chain=2)
    assert pk.independent_groups(skel, identity(5), [near, far]) == [[0], [1]]
    assert pk.independent_groups(skel, identity(5), [near, pk.Target(4, [0, 0, 0])]) == [[0, 1]]  # to the root
    both = pk.solve(skel, identity(5), [near, far])
    alone = pk.solve(skel, identity(5), [near])
    assert both.target_converged.tolist() == [True, False] and not both.converged
    assert both.residuals[0] == alone.residuals[0] and np.array_equal(both.basis[1:3], alone.basis[1:3])
    seq = pk.solve_sequence(skel, identity(5), [near, far], np.array([[near.position, far.position]] * 3))
    assert seq.target_converged.shape == (3, 2) and seq.target_converged[:, 0].all()
    assert not seq.target_converged[:, 1].any()



def two_limbs():
    """Two two-bone limbs on one root (independent groups), each with a reachable goal."""
    parents = np.array([-1, 0, 1, 0, 3])
    rest = np.tile(np.eye(4), (5, 1, 1))
    rest[1, :3, 3], rest[2, :3, 3] = [0.1, 1, 0], [0.1, 2, 0]
    rest[3, :3, 3], rest[4, :3, 3] = [-0.1, 1, 0], [-0.1, 2, 0]
    skel = pk.Skeleton(parents, rest, np.ones(5))
    return skel, [pk.Target(2, [1.0, 2.0, 0.5], chain=2), pk.Target(4, [-0.8, 1.5, -0.6], chain=2)]


def test_split_groups_false_solves_every_target_as_one_system():
    """The same two limbs solved apart take one closed-form step each; as one system they take the
    iterative path (no closed form for two targets at once), still converging: the benchmark's baseline."""
    skel, goals = two_limbs()
    apart = pk.solve(skel, identity(5), goals)
    joint = pk.solve(skel, identity(5), goals, pk.Options(split_groups=False))
    assert pk.Options().split_groups and not pk.Options(split_groups=False).split_groups
    assert apart.converged and joint.converged
    assert apart.iterations == 2 and joint.iterations > 2
    assert not np.array_equal(apart.basis, joint.basis)
    frames = np.array([[g.position for g in goals]] * 3)
    seq_apart = pk.solve_sequence(skel, identity(5), goals, frames)
    seq_joint = pk.solve_sequence(skel, identity(5), goals, frames, None, pk.Options(split_groups=False))
    assert seq_apart.iterations[0] == 2 and seq_joint.iterations[0] == joint.iterations
    assert np.array_equal(seq_joint.basis[0], joint.basis) and seq_joint.converged.all()


def test_threads_solve_groups_side_by_side_with_one_threads_bits():
    """Options.threads: two limbs (independent groups) over moving goals, one out of reach on some
    frames, give the same bits on 1, 2 or 4 threads; a negative count is refused by name."""
    skel, goals = two_limbs()
    t = np.linspace(0, 1, 40)[:, None]
    frames = np.stack([[1.0, 2.0, 0.5] + 0.6 * np.hstack([np.sin(3 * t), np.cos(2 * t), t]),
                       [-0.8, 1.5, -0.6] + 4.0 * np.hstack([t, t ** 2, np.sin(t)])], axis=1)
    assert pk.Options().threads == 0 and pk.Options(threads=2).threads == 2
    runs = []
    for threads in (1, 2, 4):
        solver = pk.SequenceSolver(skel, identity(5), goals, pk.Options(method="dls", threads=threads))
        solver.track_turns([1, 2, 3, 4], [0, 1, 0, 3])
        parts = [solver.solve(frames[a:b]) for a, b in ((0, 15), (15, 40))]
        runs.append([np.concatenate([getattr(p, name) for p in parts])
                     for name in ("basis", "residuals", "iterations", "converged", "turns")])
    assert not runs[0][3].all()  # the second limb out of reach on the later frames
    for run in runs[1:]:
        for mine, one in zip(run, runs[0]):
            assert mine.tobytes() == one.tobytes()
    for bad in (-1, 4097):
        with pytest.raises(ValueError, match="options.threads"):
            pk.solve_sequence(skel, identity(5), goals, frames, None, pk.Options(threads=bad))


def test_without_warm_start_each_frame_is_solve_from_its_own_pose():
    """Options.warm_start=False: every frame starts from poses[f] (else basis0), as Blender's IK starts
    from the keyed pose, so it is solve() of that frame alone, bit for bit; the default goes on from the
    previous frame, which differs."""
    skel, goals = two_limbs()
    t = np.linspace(0, 1, 12)[:, None]
    frames = np.stack([[1.0, 2.0, 0.5] + 0.6 * np.hstack([np.sin(3 * t), np.cos(2 * t), t]),
                       [-0.8, 1.5, -0.6] + 0.5 * np.hstack([t, t ** 2, np.sin(t)])], axis=1)
    poses = np.stack([identity(5)] * len(frames))
    poses[:, 0, :3, 3] = np.hstack([0.1 * t, 0 * t, 0 * t])  # the root moves: the goals then differ per frame
    assert pk.Options().warm_start and not pk.Options(warm_start=False).warm_start
    for given in (None, poses):
        cold = pk.solve_sequence(skel, identity(5), goals, frames, None, pk.Options(warm_start=False), given)
        warm = pk.solve_sequence(skel, identity(5), goals, frames, None, pk.Options(), given)
        differs = 0
        for f in range(len(frames)):
            for g, p in zip(goals, frames[f]):
                g.position = p
            alone = pk.solve(skel, identity(5) if given is None else poses[f], goals, pk.Options())
            assert np.array_equal(cold.basis[f], alone.basis) and cold.iterations[f] == alone.iterations
            differs += not np.array_equal(warm.basis[f], alone.basis)
        assert differs > 0


def two_limbs_on_a_still_root(partial):
    """A root no target moves and two two-bone chains on it (two independent groups); the lower bone of
    the chains in `partial` inherits no scale, so a non-uniformly scaled root leaves its chain without an
    exact Jacobian."""
    heads = [(0, 0, 0), (0.1, 0, 1), (0.1, 0, 2), (-0.1, 0, 1), (-0.1, 0, 2)]
    rest = identity(5)
    rest[:, :3, 3] = heads
    skel = pk.Skeleton([-1, 0, 1, 0, 3], rest, [1.0] * 5)
    for chain in partial:
        skel.set_inheritance((2, 4)[chain], inherit_rotation=True, inherit_scale='NONE', local_location=True)
    targets = [pk.Target(2, [0.5, 0, 2.5], chain=2), pk.Target(4, [-0.5, 0, 2.5], chain=2)]
    return skel, targets


@pytest.mark.parametrize("warm", [True, False])
def test_a_pose_no_chain_can_be_differentiated_on_is_refused_before_any_frame_by_the_callers_target(warm):
    """The frame's pose is checked with every target before any frame is solved: the error names the
    pose and the caller's target (a group's own Problem named its first target targets[0]), the same
    whatever the threads, and nothing is written. Both chains broken: the first one's error, always."""
    poses = np.tile(np.eye(4), (4, 5, 1, 1))
    poses[2, 0, :3, :3] = np.diag([1.0, 2.0, 0.5])
    for partial, named in (((1,), r"poses\[2\]: bone 3 .* targets\[1\]"), ((0, 1), r"poses\[2\]: bone 1 .* targets\[0\]")):
        skel, targets = two_limbs_on_a_still_root(partial)
        positions = np.array([[t.position for t in targets]] * 4)
        for threads in (1, 2, 2, 2, 3):
            solver = pk.SequenceSolver(skel, identity(5), targets, pk.Options(threads=threads, warm_start=warm))
            out = np.full((4, 5, 4, 4), 7.0)
            with pytest.raises(ValueError, match=named):
                solver.solve(positions, poses=poses, out=out)
            assert solver.frames_done == 0 and (out == 7.0).all()
        with pytest.raises(ValueError, match=named.split(": ")[1]):  # solve() of that pose alone says the same
            pk.solve(skel, poses[2], targets)


def test_scales_are_checked_on_the_units_a_solve_is_made_of():
    """A pose that leaves a chain's derivative inexact only for a downstream target's view of an upstream
    bone: solved in units (the default), no unit differentiates through that bone, so solve() and the
    sequence both solve it (a frame from its own pose is solve() of it, bit for bit); as one unit
    (split_groups off) both refuse it, naming that target."""
    rest = identity(4)
    rest[:, 2, 3] = [0, 1, 2, 3]
    skel = pk.Skeleton([-1, 0, 1, 2], rest, [1.0] * 4)
    skel.set_inheritance(2, inherit_rotation=True, inherit_scale='NONE', local_location=True)
    targets = [pk.Target(1, [0.3, 0.2, 1.9], chain=1), pk.Target(3, [0.2, 0.1, 2.9], chain=1)]
    poses = np.tile(np.eye(4), (3, 4, 1, 1))
    poses[1, 0, :3, :3] = np.diag([1.0, 1.5, 0.8])
    positions = np.array([[t.position for t in targets]] * 3)
    alone = pk.solve(skel, poses[1], targets)
    for warm in (True, False):
        seq = pk.solve_sequence(skel, identity(4), targets, positions, poses=poses,
                                options=pk.Options(warm_start=warm, threads=2))
        assert seq.basis.shape == (3, 4, 4, 4)
    assert np.array_equal(seq.basis[1], alone.basis)
    whole = pk.Options(split_groups=False)
    with pytest.raises(ValueError, match=r"bone 1 turns in a non-uniformly scaled frame above bones of targets\[1\]"):
        pk.solve(skel, poses[1], targets, whole)
    with pytest.raises(ValueError, match=r"poses\[1\]: bone 1 .* targets\[1\]"):
        pk.solve_sequence(skel, identity(4), targets, positions, poses=poses, options=whole)


def test_a_frame_whose_own_pose_is_refused_stops_the_solver_there_naming_the_pose_and_bone():
    """From its own pose, a frame whose locked swing axis and the other's limits allow no swing below pi
    is refused when it starts (its pose, poses[2][bone 1], named): the frames before it are done, and the
    solver goes no further (it would start from half a frame)."""
    rest = identity(3)
    rest[:, 1, 3] = [0, 1, 2]
    skel = pk.Skeleton([-1, 0, 1], rest, [1.0] * 3)
    skel.set_ik(1, lock=(True, False, False), use_limit=(False, False, True), min=(0, 0, 2.0), max=(0, 0, 2.5))
    target = pk.Target(2, [0.3, 2.5, 0.2], chain=2)
    poses = np.tile(np.eye(4), (4, 3, 1, 1))
    c, s = np.cos(2.5), np.sin(2.5)
    poses[2, 1, 1:3, 1:3] = [[c, -s], [s, c]]  # x turned 2.5: with z at least 2.0 no swing below pi
    positions = np.array([[target.position]] * 4)
    for threads in (1, 2):
        solver = pk.SequenceSolver(skel, identity(3), [target], pk.Options(warm_start=False, threads=threads))
        with pytest.raises(ValueError, match=r"poses\[2\]\[1\]: its locked x angle and the z limits"):
            solver.solve(positions, poses=poses)
        assert solver.frames_done == 2
        with pytest.raises(ValueError, match="stopped on bad input at frame 2"):
            solver.solve(positions[:1], poses=poses[:1])
