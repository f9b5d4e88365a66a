# SPDX-License-Identifier: GPL-3.0-or-later
"""A residual-over-frames plot as an RGBA array (numpy only): one coloured line per target on a log
scale with a grid line per decade; the bake writes it as PNG through Blender's image API."""
import numpy as np

COLOURS = np.array([[0.90, 0.30, 0.25], [0.25, 0.55, 0.95], [0.30, 0.75, 0.35], [0.95, 0.70, 0.20],
                    [0.70, 0.40, 0.90], [0.20, 0.80, 0.80], [0.90, 0.45, 0.70], [0.60, 0.60, 0.60]])


def plot(residuals, width=1000, height=400, floor=1e-12):
    """(height, width, 4) float image, row 0 at the bottom (Blender's pixel order)."""
    img = np.ones((height, width, 4))
    img[..., :3] = 0.12
    m, top = 40, 10
    r = np.maximum(np.asarray(residuals, float), floor)
    F = len(r)
    lo, hi = np.floor(np.log10(r.min())), np.ceil(np.log10(r.max()))
    if hi <= lo:
        hi = lo + 1
    ys = lambda v: (m + (np.log10(v) - lo) / (hi - lo) * (height - m - top)).astype(int)  # noqa: E731
    xs = lambda f: (m + f / max(F - 1, 1) * (width - 2 * m)).astype(int)  # noqa: E731
    for d in np.arange(lo, hi + 1):
        img[int(ys(np.array(10.0 ** d))), m:width - m, :3] = 0.3 if d else 0.45
    img[m:height - top, m, :3] = 0.7
    img[m, m:width - m, :3] = 0.7
    for k in range(r.shape[1]):
        x, y = xs(np.arange(F)), ys(r[:, k])
        colour = COLOURS[k % len(COLOURS)]
        for i in range(max(F - 1, 1)):  # vertical runs join neighbouring samples
            x0, x1 = x[i], x[min(i + 1, F - 1)]
            y0, y1 = sorted((y[i], y[min(i + 1, F - 1)]))
            img[y0:y1 + 2, x0:max(x1, x0 + 1), :3] = colour
        img[height - top - 8:height - top - 2, width - m - 20 * (r.shape[1] - k):width - m - 20 * (r.shape[1] - k) + 14,
            :3] = colour  # a legend swatch per target, in target order
    return img
