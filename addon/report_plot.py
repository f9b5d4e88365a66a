# SPDX-License-Identifier: GPL-3.0-or-later
"""A residual-over-frames plot as an RGBA array (numpy only): one coloured line per target on a log
scale with a grid line per decade; the bake writes it as PNG through Blender's image API."""
import numpy as np

# A 3x5 pixel font for the axis numbers ("1e-5", frame numbers): rows top to bottom, bits left to right.
GLYPHS = {"0": "111101101101111", "1": "010110010010111", "2": "111001111100111", "3": "111001111001111",
          "4": "101101111001001", "5": "111100111001111", "6": "111100111101111", "7": "111001001001001",
          "8": "111101111101111", "9": "111101111001111", "e": "000111111100111", "-": "000000111000000"}


def text(img, x, y, string, colour=(0.8, 0.8, 0.8), scale=2):
    """Draws `string` with its lower left corner at (x, y) in Blender's bottom-up pixel rows."""
    for ch in string:
        glyph = GLYPHS.get(ch)
        if glyph is not None:
            bits = np.array([int(b) for b in glyph]).reshape(5, 3)[::-1]  # bottom row first
            block = np.kron(bits, np.ones((scale, scale)))
            h, w = block.shape
            region = img[y:y + h, x:x + w, :3]
            region[block[:region.shape[0], :region.shape[1]] > 0] = colour
        x += 4 * scale


COLOURS = np.array([[0.90, 0.30, 0.25], [0.25, 0.55, 0.95], [0.30, 0.75, 0.35], [0.95, 0.70, 0.20],
                    [0.70, 0.40, 0.90], [0.20, 0.80, 0.80], [0.90, 0.45, 0.70], [0.60, 0.60, 0.60]])


def plot(residuals, width=1000, height=400, floor=1e-12):
    """(height, width, 4) float image, row 0 at the bottom (Blender's pixel order)."""
    img = np.ones((height, width, 4))
    img[..., :3] = 0.12
    m, top = 46, 10
    r = np.maximum(np.asarray(residuals, float), floor)
    F = len(r)
    lo, hi = np.floor(np.log10(r.min())), np.ceil(np.log10(r.max()))
    if hi <= lo:
        hi = lo + 1
    ys = lambda v: (m + (np.log10(v) - lo) / (hi - lo) * (height - m - top)).astype(int)  # noqa: E731
    xs = lambda f: (m + f / max(F - 1, 1) * (width - 2 * m)).astype(int)  # noqa: E731
    for d in np.arange(lo, hi + 1):
        y = int(ys(np.array(10.0 ** d)))
        img[y, m:width - m, :3] = 0.3 if d else 0.45
        text(img, 2, max(y - 5, 0), f"1e{int(d)}" if d else "1")
    text(img, m, 10, "1")
    text(img, width - m - 4 * 2 * len(str(F)), 10, str(F))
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
