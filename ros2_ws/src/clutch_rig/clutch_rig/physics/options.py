"""Step options of the physics core (:class:`SolverOptions`, refused in one line when invalid)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from ..divergence import DEFAULT_SPEED_LIMIT
from ..errors import ConfigError

__all__ = ["SolverOptions"]


@dataclass(frozen=True)
class SolverOptions:
    """Step options of the physics core.

    dt: fixed step (s); event_tol: event-time tolerance (s); tint_method: "exact" (Lagrange
    multiplier) or "paper" (eqs 19-20 estimate); arm_slip: slip (rad/s) an element must reach
    after break-away before it may lock again; energy_limit: stored energy (J) above which the
    run is declared divergent (None: 1e6 x the initial energy + 1e9 J); speed_limit: |omega|
    (rad/s) beyond which the run is declared divergent; record: keep samples. Both limits are
    checked every 128 steps and at the end of every ``advance``, see :mod:`clutch_rig.divergence`.
    """

    dt: float = 5e-4
    event_tol: float = 1e-9
    tint_method: Literal["exact", "paper"] = "exact"
    arm_slip: float = 1e-7
    energy_limit: float | None = None
    speed_limit: float = DEFAULT_SPEED_LIMIT
    record: bool = True
    max_event_iterations: int = 60
    input_hold: Literal["quadratic", "linear"] = "quadratic"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ConfigError("SolverOptions.dt must be > 0")
        if not (self.event_tol > 0):
            raise ConfigError("SolverOptions.event_tol must be > 0")
        if not (self.speed_limit > 0):
            raise ConfigError("SolverOptions.speed_limit must be > 0")
        if self.energy_limit is not None and not (self.energy_limit > 0):
            raise ConfigError("SolverOptions.energy_limit must be > 0")
        if self.tint_method not in ("exact", "paper"):
            raise ConfigError("SolverOptions.tint_method must be 'exact' or 'paper'")
        if self.input_hold not in ("quadratic", "linear"):
            raise ConfigError("SolverOptions.input_hold must be 'quadratic' or 'linear'")
