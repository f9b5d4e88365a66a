# SPDX-License-Identifier: GPL-3.0-or-later
"""Finds the compiled solver. The add-on registers without it and its panel says what is wrong."""
import sys

from .errors import PinvikError

core = None
ERROR = None
try:  # a copy bundled beside the add-on (packaged builds), else one on sys.path (tools/blender.sh)
    from . import pinvik_core as core  # noqa: F401
except ImportError:
    try:
        import pinvik_core as core  # noqa: F401
    except ImportError as exc:
        ERROR = (f"The native solver pinvik_core could not be loaded ({exc}). It must be built for "
                 f"Python {sys.version_info.major}.{sys.version_info.minor}: run `make build` in the "
                 f"PinvIK checkout and start Blender with tools/blender.sh.")

STATUS = f"pinvik_core {core.__version__}" if core is not None else "pinvik_core missing"


def require():
    """The module, or a PinvikError saying how to get it."""
    if core is None:
        raise PinvikError(ERROR)
    return core
