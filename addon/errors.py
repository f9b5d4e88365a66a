# SPDX-License-Identifier: GPL-3.0-or-later
"""The one exception the add-on reports to users: its message names the bone, object or setting."""


class PinvikError(Exception):
    """Bad input found before anything was written; operators report it and cancel."""
