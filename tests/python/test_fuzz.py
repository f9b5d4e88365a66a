"""A short seeded run of the fuzz harness (tests/fuzz/fuzz_core.py; `make fuzz` runs a long one): every
promise of pinvik_core on 2,000 random cases in four subprocesses, so a crash fails the test."""
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "fuzz"))
import fuzz_core  # noqa: E402


def test_every_promise_holds_on_seeded_random_cases():
    passed, failed, lines = fuzz_core.run(batches=4, cases=500, seed=0)
    assert failed == 0, "\n".join(lines[:20])
    assert passed == 2000


def test_cases_that_once_broke_a_promise_hold():
    """Regressions `make fuzz` found, replayed by their seeds: an analytic solve that pushed a root's
    twist against a limit of pi and returned it as -pi (the same turn, read back outside [2.39, pi]);
    priorities above a far target, whose Gauss-Newton corrections asked for turns of 1e6 rad that the
    swing's projection could not bring back inside a limit or a lock (five cases, one per batch)."""
    import numpy as np
    import pinvik_core as pk
    for seed, case in [(1154, 910), (1031, 88), (1033, 653), (1035, 426), (1039, 596), (1053, 791)]:
        assert fuzz_core.check_case(pk, fuzz_core.draw_case(np.random.default_rng([seed, case]), pk)) == []


def test_a_crashing_batch_is_counted_not_lost(monkeypatch, tmp_path):
    """The harness itself: a batch whose process dies counts all its cases as failed and names its seed."""
    crash = tmp_path / "crash.py"
    crash.write_text("import os\nos.abort()\n")
    monkeypatch.setattr(fuzz_core.os.path, "abspath", lambda _: str(crash))
    passed, failed, lines = fuzz_core.run(batches=1, cases=10, seed=7)
    assert (passed, failed) == (0, 10) and "seed=7" in lines[-1] and "died" in lines[-1]
