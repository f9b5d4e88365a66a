"""Run pytest test files inside a Blender binary (Debian's Blender 3.4 has no bundled pytest).

    blender -b --factory-startup --python-exit-code 1 \\
        --python tests/blender/run_in_blender34.py -- tests/blender/test_keyframes.py [pytest args]

Debian's blender runs on the system Python 3.11, so `apt-get install python3-pytest python3-numpy`
makes pytest (7.2) and numpy importable here. Prints pytest's report, then a last line
"N passed, M failed" (skips are in pytest's own summary line), and exits with pytest's code.
"""
import sys

import pytest


class _Count:
    """Counts tests by outcome; a failing setup or teardown counts its test as failed."""

    def __init__(self):
        self.passed, self.failed = set(), set()

    def pytest_runtest_logreport(self, report):
        if report.failed:
            self.failed.add(report.nodeid)
        elif report.passed and report.when == "call":
            self.passed.add(report.nodeid)

    def pytest_collectreport(self, report):
        if report.failed:
            self.failed.add(report.nodeid)


def main():
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if not args:
        print("usage: blender -b --python run_in_blender34.py -- TEST_FILE [pytest args]",
              file=sys.stderr)
        return 4
    count = _Count()
    code = int(pytest.main(args, plugins=[count]))
    print(f"{len(count.passed - count.failed)} passed, {len(count.failed)} failed", flush=True)
    return code


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    if code:
        # With --python-exit-code 1 an uncaught exception makes Blender exit non-zero;
        # SystemExit alone would not be reported that way on every version.
        raise SystemExit(code)
