"""The 2-3 shift controller's law, without ROS: apply pressures (and turbine torque) at a sim time.

The profiles come from :func:`clutch_rig.powertrain.shift.build_shift`, i.e. exactly the inputs
``clutch-rig shift`` runs offline with the same options. Two ways to place the final C1 apply
ramp:

* ``time``: the ramp of the built profile, at ``ramp_at`` (default 1.28 s, paper section 3.3.2);
* ``slip``: triggered when the measured C1 slip speed first falls below ``slip_threshold``
  (rad/s). The base profile is then built without a ramp, and from the trigger time on the
  pressure is blended to the line pressure ``C1_p_line`` over ``C1_ramp_time``:
  ``p = base(t) + s(t) * (C1_p_line - base_nominal(t))`` with ``s`` rising linearly from 0 to 1.
  Disturbances (fluctuation, burst) stay those of the base profile.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from types import SimpleNamespace
from typing import Literal

import numpy as np

from ..errors import ConfigError
from ..powertrain.shift import ShiftOptions, build_shift

__all__ = ["Commands", "ShiftLaw"]

NEVER = 1.0e6  # s: a ramp time that never comes


@dataclass(frozen=True)
class Commands:
    c1_pressure: float  # Pa
    b1_pressure: float  # Pa
    turbine_torque: float | None  # N m, None: leave the sim's torque-converter model in charge


class ShiftLaw:
    def __init__(self, options: ShiftOptions | None = None,
                 ramp_trigger: Literal["time", "slip"] = "time",
                 slip_threshold: float = 10.0) -> None:
        o = options or ShiftOptions()
        if ramp_trigger not in ("time", "slip"):
            raise ConfigError(f"ramp_trigger must be 'time' or 'slip', got {ramp_trigger!r}")
        if not (slip_threshold > 0 and math.isfinite(slip_threshold)):
            raise ConfigError("slip_threshold must be a positive number of rad/s")
        self.ramp_trigger = ramp_trigger
        self.slip_threshold = slip_threshold
        if ramp_trigger == "slip":
            o = replace(o, ramp_at=NEVER)
        setup = build_shift(replace(o, record=False))
        self.setup = setup
        self._c1 = setup.inputs["C1"]
        self._b1 = setup.inputs["B1"]
        self._turbine = setup.turbine_command
        self._turbine_index = setup.network.index("turbine")
        params = setup.model.params
        self._p_line = float(params["C1_p_line"])
        self._ramp_time = float(params["C1_ramp_time"])
        self._c1_nominal = build_shift(replace(o, pressure_oscillation=None, pressure_burst=None,
                                               record=False)).inputs["C1"]
        self.triggered_at: float | None = None
        self._last_t = -math.inf

    def reset(self) -> None:
        self.triggered_at = None
        self._last_t = -math.inf

    def observe_slip(self, t: float, c1_slip: float) -> None:
        """Feed the measured C1 slip speed (slip mode arms the ramp from it)."""
        if t < self._last_t:  # the sim was reset: start over
            self.reset()
        self._last_t = t
        if (self.ramp_trigger == "slip" and self.triggered_at is None and t > 0.0
                and abs(c1_slip) < self.slip_threshold
                and self._c1_nominal(t) > 0.0):
            self.triggered_at = t

    def commands(self, t: float, angle: np.ndarray | None = None,
                 omega: np.ndarray | None = None) -> Commands:
        """Commands for sim time ``t``; ``angle``/``omega`` (full coordinate vectors) are needed
        only for the turbine-torque oscillation."""
        p = float(self._c1(t))
        if self.triggered_at is not None:
            s = min(1.0, max(0.0, (t - self.triggered_at) / self._ramp_time))
            p += s * (self._p_line - float(self._c1_nominal(t)))
        torque = None
        if self._turbine is not None and angle is not None and omega is not None:
            torque = float(self._turbine(SimpleNamespace(q=angle, omega=omega)))  # type: ignore[arg-type]
        return Commands(max(p, 0.0), max(float(self._b1(t)), 0.0), torque)
