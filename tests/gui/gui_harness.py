"""What the scripts under tests/gui share inside a Blender window: their options after `--`, the checks
and the JSON result the pytest side asserts, the timer that runs a script's steps, and screenshots.

Blender keeps running after a --python file returns, and an exception inside a bpy.app.timers callback does
not make --python-exit-code fail, so the steps run in a timer that catches everything, writes the JSON and
leaves with os._exit(0 if every check passed else 1)."""
import json
import os
import sys
import time
import traceback

import bpy

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


class Run:
    """One script's run: `name` for messages, the result written to OUT/`result_file(options)`."""

    def __init__(self, name, result_file, timeout, defaults=None):
        argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
        self.options = {"out": os.path.join(ROOT, "build", "artefacts", "gui"), **(defaults or {})}
        for key, value in zip(argv[::2], argv[1::2]):
            self.options[key.lstrip("-")] = value
        self.out = os.path.abspath(self.options["out"])
        self.name, self.timeout, self.path = name, timeout, os.path.join(self.out, result_file(self.options))
        self.result = {"blender": bpy.app.version_string, "checks": {}, "errors": []}
        self.t0 = time.monotonic()
        # Without this the factory startup opens the splash ("Quick Setup") over the viewport. It is read
        # after the --python scripts have run; os._exit means the preference is never saved.
        bpy.context.preferences.view.show_splash = False

    def check(self, name, ok, detail=None):
        self.result["checks"][name] = {"ok": bool(ok), "detail": detail}
        return ok

    def finish(self):
        code = 2  # the result file could not be written
        try:
            self.result["elapsed_s"] = round(time.monotonic() - self.t0, 2)
            self.result["ok"] = not self.result["errors"] and all(c["ok"] for c in self.result["checks"].values())
            os.makedirs(self.out, exist_ok=True)
            with open(self.path, "w") as f:
                json.dump(self.result, f, indent=2)
            code = 0 if self.result["ok"] else 1
            print(f"{self.name}: {'OK' if self.result['ok'] else 'FAILED'}, result in {self.path}", flush=True)
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)  # no exit handlers: no quit.blend, no saved preferences

    def start(self, steps):
        """Runs the generator function `steps` in a timer (each yield: the seconds to wait), then finishes."""
        gen = steps()

        def tick():
            try:
                if time.monotonic() - self.t0 > self.timeout:
                    raise RuntimeError(f"{self.name} took longer than {self.timeout} s")
                return next(gen)
            except StopIteration:
                pass
            except Exception:
                self.result["errors"].append(traceback.format_exc())
                print(self.result["errors"][-1], file=sys.stderr)
            self.finish()

        bpy.app.timers.register(tick, first_interval=0.5)

    def screenshot(self, win, area, region, name):
        """The whole window as OUT/`name`; returns its path."""
        path = os.path.join(self.out, name)
        if os.path.exists(path):
            os.remove(path)
        with bpy.context.temp_override(window=win, area=area, region=region):
            ret = bpy.ops.screen.screenshot(filepath=path, check_existing=False)
        if ret != {'FINISHED'} or not os.path.exists(path):
            raise RuntimeError(f"screen.screenshot returned {ret}, {path} exists: {os.path.exists(path)}")
        return path


def view3d(win):
    """The window's 3D viewport: (area, its WINDOW region, its UI region)."""
    area = next(a for a in win.screen.areas if a.type == 'VIEW_3D')
    return (area, next(r for r in area.regions if r.type == 'WINDOW'),
            next(r for r in area.regions if r.type == 'UI'))
