# SPDX-License-Identifier: GPL-3.0-or-later
"""The one exception the add-on reports to users: its message names the bone, object or setting."""
import numpy as np


class PinvikError(Exception):
    """Bad input found before anything was written; operators report it and cancel."""


def require_bool(name, value):
    """Refuses, naming the argument, a value that is not True or False (a string "False" is true)."""
    if not isinstance(value, (bool, np.bool_)):
        raise PinvikError(f"{name} must be True or False, not {value!r}")
