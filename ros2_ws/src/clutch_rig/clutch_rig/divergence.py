"""The divergence guard: when a simulated state may no longer be published as a valid one.

A run has diverged when its stored energy is not a finite number at or below the limit, or when
any angular velocity lies beyond a physical bound. The energy test is written as
``not (energy <= limit)`` on purpose: ``nan > limit`` is False, and whether an overflowing state
gives inf or NaN inside ``K @ q`` (inf - inf) depends on the order in which the machine's BLAS
kernel sums, so a guard written as ``energy > limit`` passes or fails by floating-point luck.
The speed bound catches a run that explodes while its energy still overflows to NaN, and does so
long before the numbers overflow at all.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["DEFAULT_SPEED_LIMIT", "divergence"]

#: |omega| bound [rad/s]: 1e5 rad/s is about 955 000 rpm, some 100x beyond any driveline shaft
DEFAULT_SPEED_LIMIT = 1.0e5


def divergence(energy: float, energy_limit: float, omega: np.ndarray,
               speed_limit: float = DEFAULT_SPEED_LIMIT) -> str | None:
    """Why the state has diverged, or None while it is valid.

    ``energy`` [J] is the stored energy of the state, ``omega`` [rad/s] its velocities."""
    if not (energy <= energy_limit):  # also true for NaN: see the module docstring
        if math.isnan(energy):
            return "non-finite energy (NaN)"
        return f"energy {energy:.3g} J above the limit {energy_limit:.3g} J"
    if omega.size:
        peak = float(np.max(np.abs(omega)))
        if not (peak <= speed_limit):
            if math.isnan(peak):
                return "non-finite angular velocity"
            return f"|angular velocity| {peak:.3g} rad/s beyond the bound {speed_limit:.3g} rad/s"
    return None
