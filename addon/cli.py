# SPDX-License-Identifier: GPL-3.0-or-later
"""Headless batch baking:

    blender -b scene.blend --python-exit-code 1 --python addon/cli.py -- --armature Armature \\
        [--frames 1-250] [--step 1] [--source targets|constraints] [--output baked.blend] \\
        [--report report.json] [--plot report.svg] [--max-error 0.001] [--current-action] [--after mute]
    blender -b --python-exit-code 1 --python addon/cli.py -- --armature Armature --files a.blend b.blend \\
        --output-dir out/

Exit codes: 0 done, 2 bad arguments (named), 1 any other error (one line on stderr).
"""
import argparse
import contextlib
import json
import os
import sys
import tempfile
import time


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        sys.stderr.write(f"pinvik: error: {message}\n")
        raise SystemExit(2)


def _frames(text):
    try:
        a, b = (int(v) for v in text.split("-", 1)) if "-" in text.strip("-") else (int(text), int(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a frame range like 1-250") from None
    if b < a:
        raise argparse.ArgumentTypeError(f"'{text}': the end frame comes before the start")
    return a, b


def parser():
    p = _Parser(prog="pinvik", description="Bake an armature's PinvIK targets or IK constraints into keys.")
    p.add_argument("--armature", required=True, help="name of the armature object to bake")
    p.add_argument("--frames", type=_frames, help="frame range A-B (default: the scene's range)")
    p.add_argument("--step", type=int, default=1, help="bake every STEP frames (default 1)")
    p.add_argument("--source", choices=("targets", "constraints"), default="targets",
                   help="bake the PinvIK target list (default) or the armature's IK constraints")
    p.add_argument("--current-action", action="store_true",
                   help="replace the baked channels in the current action instead of keying a new one")
    p.add_argument("--after", choices=("keep", "mute", "remove"), default="mute",
                   help="what to do with baked IK constraints afterwards (default: mute)")
    p.add_argument("--bake-from", choices=("pose", "previous"),
                   help="each frame starts from its keyed pose, as Blender's IK does, or from the frame before "
                        "(default: the armature's Bake From setting)")
    p.add_argument("--max-error", type=float,
                   help="key only the frames needed to keep every effector within this distance of the full bake")
    p.add_argument("--output", help="save the baked file here (.blend)")
    p.add_argument("--report", help="write the JSON report here")
    p.add_argument("--plot", help="write an SVG of each target's residual over the frames here (.svg)")
    p.add_argument("--files", nargs="+", help="batch: bake each of these .blend files")
    p.add_argument("--output-dir", help="batch: where each file's baked .blend, report and plot go")
    return p


def _import_pinvik():
    """The add-on package: enabled already (tools/blender.sh), else loaded from this file's folder."""
    try:
        import pinvik
        return pinvik
    except ImportError:
        import importlib.util
        here = os.path.dirname(os.path.abspath(__file__))
        spec = importlib.util.spec_from_file_location("pinvik", os.path.join(here, "__init__.py"),
                                                      submodule_search_locations=[here])
        module = importlib.util.module_from_spec(spec)
        sys.modules["pinvik"] = module
        spec.loader.exec_module(module)
        return module


def _argv():
    return sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []


def progress_line(name):
    """Prints each new tenth of the bake (sampling, then solving) to stderr."""
    shown = [-1]

    def show(fraction):
        tenth = int(fraction * 10 + 1e-9)
        if tenth != shown[0]:
            shown[0] = tenth
            end = "\n" if fraction >= 1.0 else ""
            sys.stderr.write(f"\rpinvik: {name}: baking {10 * tenth:3d}%{end}")
            sys.stderr.flush()
    return show


def bake_open_file(args, output, report_path, plot_path):
    import bpy
    import pinvik
    from pinvik.errors import PinvikError

    obj = bpy.data.objects.get(args.armature)
    if obj is None:
        raise PinvikError(f"No object named '{args.armature}' in {bpy.data.filepath or 'the file'}")
    scene = bpy.context.scene
    start, end = args.frames or (scene.frame_start, scene.frame_end)
    if bpy.context.view_layer.objects.get(obj.name) is not None:
        bpy.context.view_layer.objects.active = obj
    options = None
    if args.bake_from:  # the file's own setting stays as it is
        options = pinvik.bake.bake_options(obj)
        options.warm_start = args.bake_from == "previous"
    report = pinvik.api.bake(obj, start, end, args.step, source=args.source, new_action=not args.current_action,
                             after=args.after, progress=progress_line(obj.name), max_error=args.max_error,
                             options=options)
    summary = report.summary()
    for key, value in summary.items():
        print(f"{key:>22}: {value:.6g}" if isinstance(value, float) else f"{key:>22}: {value}")
    if report_path:
        data = {"summary": summary, "frames": report.frames.tolist(), "targets": report.targets,
                "residuals": report.residuals.tolist(), "rotation_residuals": report.rotation_residuals.tolist(),
                "iterations": report.iterations.tolist(), "converged": report.converged.tolist(),
                "target_converged": report.target_converged.tolist(), "flips": report.flips}
        with replacing(report_path) as tmp:
            with open(tmp, "w") as fh:
                json.dump(data, fh, indent=1)
    if plot_path:
        with replacing(plot_path) as tmp:
            with open(tmp, "w") as fh:
                fh.write(pinvik.report_plot.svg(report.frames, report.residuals, report.targets, obj.pinvik.tolerance,
                                                report.flips, title=f"PinvIK bake of '{obj.name}': residual per target"))
    if output:
        bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(output), copy=True)
    return report


@contextlib.contextmanager
def replacing(path):
    """A temporary path beside `path`, renamed over it once written: a failed write leaves what was
    there, and nobody sees a half-written file."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".pinvik-", suffix=os.path.splitext(path)[1], dir=folder)
    os.close(fd)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def check_paths(inputs, outputs):
    """Refuses (exit 2, naming both) an output that is an input or another output: the bake would
    overwrite what it reads, or one output another. `outputs`: (argument, path) pairs."""
    seen = {os.path.realpath(p): f"input file '{p}'" for p in inputs}
    for arg, path in outputs:
        if not path:
            continue
        key = os.path.realpath(path)
        if key in seen:
            parser().error(f"argument {arg}: '{path}' is the same file as the {seen[key]}")
        seen[key] = f"{arg} '{path}'"


def main(argv):
    args = parser().parse_args(argv)
    if args.step < 1:
        parser().error(f"argument --step: must be >= 1, got {args.step}")
    if args.max_error is not None and not args.max_error > 0:
        parser().error(f"argument --max-error: must be > 0, got {args.max_error}")
    if args.files and not args.output_dir:
        parser().error("argument --files needs --output-dir")
    import bpy
    pinvik = _import_pinvik()
    from pinvik.errors import PinvikError
    if not hasattr(bpy.types.Object, "pinvik"):
        pinvik.register()
    try:
        if not args.files:
            check_paths([bpy.data.filepath] if bpy.data.filepath else [],
                        [("--output", args.output), ("--report", args.report), ("--plot", args.plot)])
            if args.plot and not args.plot.lower().endswith(".svg"):
                parser().error(f"argument --plot: the plot is SVG (real text: names, axes, tolerance); name it "
                               f".svg, not '{args.plot}'")
            bake_open_file(args, args.output, args.report, args.plot)
            return 0
        for path in args.files:
            if not os.path.isfile(path):
                parser().error(f"argument --files: no such file '{path}'")
        stems = [os.path.join(args.output_dir, os.path.splitext(os.path.basename(p))[0]) for p in args.files]
        check_paths(args.files, [("--output-dir", f"{stem}{ext}") for stem in stems
                                 for ext in (".baked.blend", ".report.json", ".report.svg")])
        os.makedirs(args.output_dir, exist_ok=True)
        started = time.perf_counter()
        for path, stem in zip(args.files, stems):
            bpy.ops.wm.open_mainfile(filepath=os.path.abspath(path))
            print(f"pinvik: {path}")
            bake_open_file(args, f"{stem}.baked.blend", f"{stem}.report.json", f"{stem}.report.svg")
        print(f"pinvik: baked {len(args.files)} file(s) in {time.perf_counter() - started:.2f} s")
        return 0
    except PinvikError as exc:
        sys.stderr.write(f"pinvik: error: {exc}\n")
        return 1


def _run():
    try:
        code = main(_argv())
    except SystemExit as exc:  # argparse: --help (0) and bad arguments (2)
        code = exc.code if isinstance(exc.code, int) else 2
    except Exception as exc:  # noqa: BLE001 - one line, not a traceback, for anything unexpected
        sys.stderr.write(f"pinvik: error: {type(exc).__name__}: {exc}\n")
        code = 1
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # Blender would turn SystemExit into its own exit code; this is exact


if __name__ == "__main__":
    _run()
