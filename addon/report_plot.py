# SPDX-License-Identifier: GPL-3.0-or-later
"""The bake report's picture: each target's residual over the frames, as SVG (no bpy, no plotting library).

SVG because its text is real text: effector names in a legend, labelled axes, numbers that stay sharp at
any zoom, and a file any browser or image viewer opens; a PNG would need a font renderer Blender's
Python does not ship. Log scale on the residual axis, the tolerance as a dashed line, the frames where a
bone popped (flips) marked along the top.
"""
import math
from xml.sax.saxutils import escape

import numpy as np

COLOURS = ("#d9473a", "#3f7fe0", "#3aa653", "#e8a321", "#9a5bd6", "#22b5b5", "#d9639f", "#808080")
WIDTH, HEIGHT = 1000, 440
LEFT, RIGHT, TOP, BOTTOM = 78, 230, 46, 52  # margins around the plotting area; the legend sits right


def _nice_step(span, count=8):
    """A 1, 2 or 5 times a power of ten step giving about `count` ticks over `span`."""
    raw = max(span, 1e-9) / count
    power = 10.0 ** math.floor(math.log10(raw))
    return next(m * power for m in (1, 2, 5, 10) if m * power >= raw)


def svg(frames, residuals, names, tolerance, flips=None, title="PinvIK bake: residual per target"):
    """The SVG document (a string). frames (F,), residuals (F, k) armature units, names (k,) effector
    names, tolerance the solve's, flips {bone: [frames]} or None."""
    frames = np.asarray(frames, dtype=float)
    r = np.asarray(residuals, dtype=float).reshape(len(frames), -1)
    floor = min(tolerance / 100.0, 1e-9) if tolerance > 0 else 1e-12
    shown = np.maximum(np.where(np.isfinite(r), r, floor), floor)
    lo = math.floor(math.log10(min(shown.min(), tolerance if tolerance > 0 else shown.min())))
    hi = math.ceil(math.log10(max(shown.max(), tolerance if tolerance > 0 else shown.max())))
    if tolerance > 0:  # a decade above the tolerance line, so it never sits on the frame's edge
        hi = max(hi, math.floor(math.log10(tolerance)) + 1)
    hi = max(hi, lo + 1)
    f0, f1 = (float(frames[0]), float(frames[-1])) if len(frames) else (0.0, 1.0)
    if f1 <= f0:
        f1 = f0 + 1.0
    x0, x1, y0, y1 = LEFT, WIDTH - RIGHT, HEIGHT - BOTTOM, TOP  # y0: the bottom edge
    xs = lambda f: x0 + (f - f0) / (f1 - f0) * (x1 - x0)  # noqa: E731
    ys = lambda v: y0 - (math.log10(v) - lo) / (hi - lo) * (y0 - y1)  # noqa: E731

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{HEIGHT}" '
           f'viewBox="0 0 {WIDTH} {HEIGHT}" font-family="sans-serif" font-size="12">',
           f'<rect width="{WIDTH}" height="{HEIGHT}" fill="white"/>',
           f'<text x="{x0}" y="24" font-size="15" font-weight="bold">{escape(title)}</text>']
    for d in range(lo, hi + 1):  # a grid line and a label per decade
        y = ys(10.0 ** d)
        out.append(f'<line x1="{x0}" y1="{y:.1f}" x2="{x1}" y2="{y:.1f}" stroke="#e3e3e3"/>')
        out.append(f'<text x="{x0 - 6}" y="{y + 4:.1f}" text-anchor="end">1e{d}</text>')
    step = _nice_step(f1 - f0)
    tick = math.ceil(f0 / step) * step
    while tick <= f1 + 1e-9:
        x = xs(tick)
        out.append(f'<line x1="{x:.1f}" y1="{y0}" x2="{x:.1f}" y2="{y0 + 5}" stroke="black"/>')
        out.append(f'<text x="{x:.1f}" y="{y0 + 19}" text-anchor="middle">{tick:g}</text>')
        tick += step
    out.append(f'<rect x="{x0}" y="{y1}" width="{x1 - x0}" height="{y0 - y1}" fill="none" stroke="black"/>')
    out.append(f'<text x="{(x0 + x1) / 2:.1f}" y="{HEIGHT - 12}" text-anchor="middle">frame</text>')
    out.append(f'<text x="18" y="{(y0 + y1) / 2:.1f}" text-anchor="middle" '
               f'transform="rotate(-90 18 {(y0 + y1) / 2:.1f})">residual (armature units, log scale)</text>')
    if tolerance > 0:
        y = ys(tolerance)
        out.append(f'<line x1="{x0}" y1="{y:.1f}" x2="{x1}" y2="{y:.1f}" stroke="black" stroke-dasharray="6 4"/>')
        out.append(f'<text x="{x1 - 4}" y="{y - 5:.1f}" text-anchor="end">tolerance {tolerance:g}</text>')
    for bone, at in sorted((flips or {}).items()):  # pops: a tick per frame along the top edge
        for f in at:
            x = xs(float(f))
            out.append(f'<line x1="{x:.1f}" y1="{y1}" x2="{x:.1f}" y2="{y1 + 10}" stroke="#b00000" stroke-width="2">'
                       f'<title>flip: {escape(bone)} at frame {f:g}</title></line>')
    for k in range(r.shape[1]):
        colour = COLOURS[k % len(COLOURS)]
        points = " ".join(f"{xs(f):.1f},{ys(v):.1f}" for f, v in zip(frames, shown[:, k]))
        out.append(f'<polyline points="{points}" fill="none" stroke="{colour}" stroke-width="1.5"/>')
    lx, ly = x1 + 18, y1 + 6  # the legend: one row per target, then the flips
    out.append(f'<text x="{lx}" y="{ly}" font-weight="bold">effector (max residual)</text>')
    for k in range(r.shape[1]):
        y = ly + 20 * (k + 1)
        name = names[k] if k < len(names) else f"target {k + 1}"
        worst = np.nanmax(r[:, k]) if len(r) else float("nan")
        out.append(f'<line x1="{lx}" y1="{y - 4}" x2="{lx + 22}" y2="{y - 4}" stroke="{COLOURS[k % len(COLOURS)]}" '
                   f'stroke-width="3"/>')
        out.append(f'<text x="{lx + 28}" y="{y}">{escape(str(name))} ({worst:.1e})</text>')
    y = ly + 20 * (r.shape[1] + 2)
    count = sum(len(v) for v in (flips or {}).values())
    out.append(f'<line x1="{lx + 10}" y1="{y - 12}" x2="{lx + 10}" y2="{y - 2}" stroke="#b00000" stroke-width="2"/>')
    out.append(f'<text x="{lx + 28}" y="{y}">flips: {count}</text>')
    for i, (bone, at) in enumerate(sorted((flips or {}).items())[:6]):
        frames_text = ", ".join(f"{f:g}" for f in at[:5]) + (" ..." if len(at) > 5 else "")
        out.append(f'<text x="{lx + 28}" y="{y + 16 * (i + 1)}" font-size="11">{escape(bone)}: {frames_text}</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"
