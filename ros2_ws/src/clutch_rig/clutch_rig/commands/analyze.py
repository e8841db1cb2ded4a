"""``clutch-rig analyze PATH.mcap --out DIR``: see :mod:`clutch_rig.bag.analyze`."""

from __future__ import annotations

from ..bag.analyze import register

__all__ = ["register"]
