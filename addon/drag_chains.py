# SPDX-License-Identifier: GPL-3.0-or-later
"""Which bones a drag may move: the dragged bone's chain and each pin's (no bpy here).

The dragged chain runs from the dragged bone up towards the root and stops below the first bone PinvIK
may not move (a constraint or driver acts on it), or at the length the user asked for. A pin only
takes part when the drag moves it, that is when the dragged chain holds the pinned bone or one of its
parents; its own chain then runs from the pinned bone up to the top of the dragged chain, so that the
bones a pin may turn are those the drag could turn them through, and nothing above the drag's top moves.
A pin whose way to the dragged chain crosses a bone PinvIK may not move cannot be held (what acts on that
bone decides where the pin goes): the caller refuses the drag, naming both.
"""
from dataclasses import dataclass


@dataclass
class DragChains:
    dragged: list        # bone indices, the dragged bone (or, dragging the head, its parent) first
    longest: int         # the most bones the dragged chain can hold
    pins: dict           # pinned bone index -> its chain (indices, the pinned bone first)
    unheld: dict         # pinned bone index -> the bone between it and the drag that may not move
    stopped_by: int      # the bone above the longest chain, or -1 when it reaches the root


def _path(parents, bone):
    out = []
    while bone >= 0:
        out.append(bone)
        bone = int(parents[bone])
    return out


def _movable_prefix(path, blocked):
    for i, b in enumerate(path):
        if b in blocked:
            return path[:i], b
    return path, -1


def drag_chains(parents, bone, use_tail, chain, pinned, blocked, rigid=()):
    """DragChains for a drag of `bone`'s tail (or head) with at most `chain` bones (0: as many as can
    move); `pinned`: indices of pinned bones; `blocked`: indices PinvIK may not move; `rigid`: bones a
    chain passes through without turning them (none ends the dragged chain: they would add nothing).
    ValueError when the drag could move nothing."""
    start = _path(parents, bone)
    if not use_tail:
        start = start[1:]  # the head moves with the parents only
    movable, stop = _movable_prefix(start, blocked)
    while movable and movable[-1] in rigid:
        stop = movable.pop()
    if not movable or all(b in rigid for b in movable):
        raise ValueError("nothing above it can move" if start else "it has no parent to move")
    length = len(movable) if chain <= 0 else min(chain, len(movable))
    dragged = movable[:length]
    top, members = dragged[-1], set(dragged)
    pins, unheld = {}, {}
    for p in sorted(set(pinned) - ({bone} if use_tail else set())):
        path = _path(parents, p)
        if not members.intersection(path):
            continue  # the drag does not move it
        reach = path[:path.index(top) + 1]  # the dragged chain is a run of parents: its top is there
        pins[p], blocker = _movable_prefix(reach, blocked)
        if blocker >= 0:
            unheld[p] = blocker
            del pins[p]
    return DragChains(dragged, len(movable), pins, unheld, stop)
