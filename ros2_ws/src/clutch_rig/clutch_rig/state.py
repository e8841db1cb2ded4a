"""Friction-element states and the single state-transition rule (paper eq 17, done exactly)."""

from __future__ import annotations

from enum import IntEnum, StrEnum

__all__ = ["ClutchState", "EventKind", "next_state"]


class ClutchState(IntEnum):
    """State of one friction element; the int values are the codes stored in results."""

    OPEN = 0  # normal force <= 0: transmits nothing
    SLIPPING = 1  # transmits sgn(slip) * capacity(mu(|slip|), F)
    STUCK = 2  # both sides move together; transmits the constraint torque Tint


class EventKind(StrEnum):
    LOCK = "LOCK"  # slip reached zero with |Tint| <= Tst
    BREAK_AWAY = "BREAK_AWAY"  # a stuck element's |Tint| exceeded Tst
    OPEN = "OPEN"  # normal force fell to <= 0
    CLOSE = "CLOSE"  # normal force rose above 0
    REVERSAL = "REVERSAL"  # slip passed through zero with |Tint| > Tst (slips the other way)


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
