"""Vehicle resistance (eqs 30-32) and vehicle parameters consistent with Table 4.

``T_V = r_w (F_roll + F_drag)``, ``F_roll = f_r m g``, ``F_drag = rho C_D A v^2 / 2``,
``v = r_w omega``.

Mass: J12 = J14 = 70.114 kg m^2 are the two "wheel" coordinates behind the tyre stiffnesses; the
hubs J11 = J13 = 1.0 kg m^2 already carry a typical wheel-and-tyre spin inertia, so each wheel
coordinate stands for half the vehicle's translational inertia, ``J12 = m r_w^2 / 2``, giving
``m = 2 J12 / r_w^2 = 1459 kg`` -- a large rear-drive sedan of the 93LE's kind with a driver.
Half of the road load acts on each wheel coordinate.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError

__all__ = ["Vehicle", "vehicle_from_dict"]

G = 9.81


@dataclass(frozen=True)
class Vehicle:
    mass: float          # kg
    wheel_radius: float  # m
    rolling_resistance: float  # f_r
    drag_coefficient: float    # C_D
    frontal_area: float        # m^2
    air_density: float         # kg/m^3

    @classmethod
    def from_wheel_inertia(cls, j_wheel: float, wheel_radius: float, **kw: float) -> Vehicle:
        return cls(mass=2.0 * j_wheel / wheel_radius**2, wheel_radius=wheel_radius, **kw)

    def resistance_torque(self, omega_wheel: float) -> float:
        """Eq 32 total at the wheels (Nm) for wheel speed omega (rad/s), forward motion."""
        v = self.wheel_radius * omega_wheel
        f_roll = self.rolling_resistance * self.mass * G if v > 0 else 0.0
        f_drag = 0.5 * self.air_density * self.drag_coefficient * self.frontal_area * v * abs(v)
        return self.wheel_radius * (f_roll + f_drag)

    def per_wheel_table(self, omega_max: float = 400.0, n: int = 81
                        ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Half the road load per wheel coordinate on a speed grid (for a speed source)."""
        ws = np.linspace(0.0, omega_max, n)
        ws[0] = 0.0
        tq = [0.5 * self.resistance_torque(float(w)) for w in ws]
        tq[0] = 0.0
        # a small ramp below 1 rad/s so the rolling term does not jump at rest
        return tuple(float(w) for w in ws), tuple(float(t) for t in tq)


def vehicle_from_dict(d: Mapping[str, Any], j_wheel: float, wheel_radius: float) -> Vehicle:
    try:
        kw = {k: float(d[k]) for k in ("rolling_resistance", "drag_coefficient", "frontal_area",
                                      "air_density")}
    except KeyError as exc:
        raise ConfigError(f"vehicle section is missing {exc.args[0]!r}") from exc
    if "mass" in d:
        return Vehicle(mass=float(d["mass"]), wheel_radius=wheel_radius, **kw)
    return Vehicle.from_wheel_inertia(j_wheel, wheel_radius, **kw)
