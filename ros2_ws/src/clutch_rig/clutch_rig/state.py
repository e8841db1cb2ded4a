"""Friction-element states, event kinds, their one mapping to the clutch_msgs constants, and the
state-transition rule (paper eq 17, done exactly).

Two integer encodings exist, each in one place: :class:`ClutchState` is the code stored in results
(``SimulationResult.element_state``, ``result.npz``, the golden file: 0 OPEN, 1 SLIPPING,
2 STUCK); :class:`ElementStateCode` is the wire code of ``clutch_msgs/FrictionElementState``
(0 STUCK, 1 SLIPPING, 2 OPEN) found in bags. Convert only with :meth:`ClutchState.msg_code` /
:meth:`ClutchState.from_msg_code` (or the arrays :func:`states_from_msg_codes`); nothing else
spells either encoding as bare integers.
"""

from __future__ import annotations

from enum import IntEnum, StrEnum

import numpy as np

__all__ = ["ClutchState", "ElementStateCode", "EventKind", "next_state", "states_from_msg_codes"]


class ElementStateCode(IntEnum):
    """The ``clutch_msgs/FrictionElementState`` constants (ros2_ws/src/clutch_msgs/msg/
    FrictionElementState.msg), the element-state codes written to bags."""

    STUCK = 0
    SLIPPING = 1
    OPEN = 2


class ClutchState(IntEnum):
    """State of one friction element; the int values are the codes stored in results."""

    OPEN = 0  # normal force <= 0: transmits nothing
    SLIPPING = 1  # transmits sgn(slip) * capacity(mu(|slip|), F)
    STUCK = 2  # both sides move together; transmits the constraint torque Tint

    @property
    def msg_code(self) -> ElementStateCode:
        """The ``clutch_msgs/FrictionElementState`` constant of this state."""
        return ElementStateCode[self.name]

    @staticmethod
    def from_msg_code(code: int) -> ClutchState:
        """The state of a ``FrictionElementState.state`` value (ValueError for an unknown code)."""
        return ClutchState[ElementStateCode(code).name]


class EventKind(StrEnum):
    """Kind of a transition event; the declaration order is the ``clutch_msgs/StickSlipEvent``
    constant order (LOCK = 0 ... REVERSAL = 4), see :attr:`msg_code`."""

    LOCK = "LOCK"  # slip reached zero with |Tint| <= Tst
    BREAK_AWAY = "BREAK_AWAY"  # a stuck element's |Tint| exceeded Tst
    OPEN = "OPEN"  # normal force fell to <= 0
    CLOSE = "CLOSE"  # normal force rose above 0
    REVERSAL = "REVERSAL"  # slip passed through zero with |Tint| > Tst (slips the other way)

    @property
    def msg_code(self) -> int:
        """The ``clutch_msgs/StickSlipEvent`` constant of this kind."""
        return list(EventKind).index(self)

    @staticmethod
    def from_msg_code(code: int) -> EventKind:
        """The kind of a ``StickSlipEvent.kind`` value (ValueError for an unknown code)."""
        kinds = list(EventKind)
        if not 0 <= int(code) < len(kinds):
            raise ValueError(f"{code} is not a StickSlipEvent kind code")
        return kinds[int(code)]


#: ElementStateCode value -> ClutchState value, as a lookup array (index = wire code)
_FROM_MSG = np.array([int(ClutchState.from_msg_code(c)) for c in ElementStateCode], dtype=int)


def states_from_msg_codes(codes: np.ndarray, unknown: ClutchState = ClutchState.OPEN) -> np.ndarray:
    """ClutchState codes of an array of ``FrictionElementState.state`` values (floats from a bag
    table allowed); a non-finite or unknown code reads as ``unknown``."""
    c = np.asarray(codes, dtype=float)
    ok = np.isfinite(c) & (c >= 0) & (c < _FROM_MSG.size) & (c == np.round(c))
    out = np.full(c.shape, int(unknown), dtype=int)
    out[ok] = _FROM_MSG[c[ok].astype(int)]
    return out


def next_state(state: ClutchState, slip: float, tint: float, tst: float, normal_force: float,
               slip_tol: float = 0.0) -> ClutchState:
    """The one transition rule, evaluated by the engine at located event times.

    * ``normal_force <= 0`` -> OPEN (whatever the state);
    * STUCK stays STUCK while ``|tint| <= tst``, else breaks away to SLIPPING;
    * SLIPPING / OPEN with ``|slip| <= slip_tol`` locks (STUCK) if ``|tint| <= tst``, else keeps
      SLIPPING (in the direction of ``tint``, decided by the engine);
    * otherwise SLIPPING.
    """
    if normal_force <= 0.0:
        return ClutchState.OPEN
    if state is ClutchState.STUCK:
        return ClutchState.STUCK if abs(tint) <= tst else ClutchState.SLIPPING
    if abs(slip) <= slip_tol:
        return ClutchState.STUCK if abs(tint) <= tst else ClutchState.SLIPPING
    return ClutchState.SLIPPING
