"""Sub-commands beyond `simulate` (registered by `ehsjax._cli`)."""

from __future__ import annotations


def register(sub, add_common, add_solver):
    return None
