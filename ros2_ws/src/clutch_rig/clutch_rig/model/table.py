"""The one clamped linear table: every tabulated lookup of the model (piecewise-linear profiles,
tabulated friction, speed tables of torque sources) has these semantics, and the compiled kernel
evaluates exactly this (``clutch_rig.physics.kernel.lookup`` over the rows ``xs, ys, dy, dx``).

* x <= xs[0] gives ys[0], x >= xs[-1] gives ys[-1] (clamped);
* inside, the interval is the one of ``bisect_right`` (xs[i-1] <= x < xs[i]) and the value
  ``ys[i-1] + dy[i] (x - xs[i-1]) / dx[i]``; an interval of zero width (a step: two equal xs)
  gives ys[i], the value after the step.

``dy`` and ``dx`` are public (the interval differences, dy[0] = 0, dx[0] = 1), so an encoder
reads them rather than recomputing private fields.  The model classes with a table
(:class:`~clutch_rig.profiles.PiecewiseLinear`, :class:`~clutch_rig.friction.TabulatedMu`,
:class:`~clutch_rig.network.SpeedTable`) hold one as their public ``table`` field.
"""

from __future__ import annotations

import bisect
import itertools
from dataclasses import dataclass, field

from ..errors import ConfigError

__all__ = ["Table"]


@dataclass(frozen=True)
class Table:
    xs: tuple[float, ...]
    ys: tuple[float, ...]
    strictly_increasing: bool = True  # False admits steps (equal consecutive xs)
    dy: tuple[float, ...] = field(init=False, repr=False, compare=False)
    dx: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        xs, ys = tuple(float(x) for x in self.xs), tuple(float(y) for y in self.ys)
        if len(xs) != len(ys) or not xs:
            raise ConfigError("a table needs equally long, non-empty xs and ys")
        for a, b in itertools.pairwise(xs):
            if b < a or (self.strictly_increasing and b == a):
                raise ConfigError("table xs must be "
                                  + ("strictly increasing" if self.strictly_increasing
                                     else "non-decreasing"))
        object.__setattr__(self, "xs", xs)
        object.__setattr__(self, "ys", ys)
        object.__setattr__(self, "dy", (0.0, *(ys[i] - ys[i - 1] for i in range(1, len(ys)))))
        object.__setattr__(self, "dx", (1.0, *(xs[i] - xs[i - 1] for i in range(1, len(xs)))))

    @classmethod
    def of(cls, xs: tuple[float, ...], ys: tuple[float, ...], what: str,
           strictly_increasing: bool = True) -> Table:
        """The table of (xs, ys); an invalid one is refused as ``"<what>: <reason>"``."""
        try:
            return cls(tuple(xs), tuple(ys), strictly_increasing)
        except ConfigError as e:
            raise ConfigError(f"{what}: {e}") from None

    def __call__(self, x: float) -> float:
        xs, ys = self.xs, self.ys
        if x <= xs[0]:
            return ys[0]
        if x >= xs[-1]:
            return ys[-1]
        i = bisect.bisect_right(xs, x)
        d = self.dx[i]
        if d == 0.0:
            return ys[i]
        return ys[i - 1] + self.dy[i] * (x - xs[i - 1]) / d

    def slope(self, x: float) -> float:
        """dy/dx of the interval holding x (an interval end takes the interval after it, the last
        end the last interval); 0 outside [xs[0], xs[-1]] and for a one-row table."""
        xs = self.xs
        if len(xs) < 2 or x < xs[0] or x > xs[-1]:
            return 0.0
        i = min(max(bisect.bisect_right(xs, x), 1), len(xs) - 1)
        return self.dy[i] / self.dx[i]
