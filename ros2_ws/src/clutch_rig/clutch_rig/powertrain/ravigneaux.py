"""Ravigneaux (two-stage) planetary kinematics: the two Willis velocity constraints.

Members: forward (small) sun ``Sf`` meshing with the short pinions, reverse (large) sun ``Sr``
meshing with the long pinions, the planet carrier ``C`` holding both pinion sets, and the ring ``R``
meshing with the long pinions.  With the tooth ratios ``rf = Z_Sf / Z_R`` and ``rr = Z_Sr / Z_R``:

* reverse sun - long pinion - ring (a simple planetary, one mesh reversal between sun and ring)::

      (omega_R - omega_C) + rr (omega_Sr - omega_C) = 0

* forward sun - short pinion - long pinion - ring (a double-pinion planetary: two reversals)::

      (omega_R - omega_C) - rf (omega_Sf - omega_C) = 0

Both are holonomic (they hold for the angles too) and become two
:class:`~clutch_rig.network.GearConstraint` rows, ``sum(coef * omega) = 0`` (configs/at13.yaml).

Gear states of the 93LE (Table 3; input -> output is the ring):

=======  ==========================================  =============================
gear     input / held                                overall ratio omega_in/omega_R
=======  ==========================================  =============================
1st      Sf driven, C held                           1 / rf
2nd      Sf driven, Sr held                          (rf + rr) / (rf (1 + rr))
3rd      Sf and C driven together (C1 + C2)          1
4th      C driven, Sr held                           1 / (1 + rr)
reverse  Sr driven, C held                           -1 / rr
=======  ==========================================  =============================

With Z_R/Z_Sf = 2.393 and Z_R/Z_Sr = 2.094 (the 1st and reverse ratios of Table 3) the ideal set
gives 1st 2.393, 3rd 1.000, 4th 0.677 and reverse -2.094 exactly, but 2nd = 1.450, not the 1.480
printed.  Two tooth ratios fix all five ratios, so no rigid Ravigneaux set gives all of Table 3.
**Choice (see docs/at13.md): keep the ideal tooth ratios and accept 2nd = 1.450** -- it keeps four
of the five printed ratios exact (and is, as far as we know, the 2nd-gear ratio usually quoted for
this transmission family), whereas forcing 1.480 moves reverse to -1.902 and 4th to 0.655 (keeping
1st) or 1st to 2.485 (keeping reverse and 4th).  :func:`fit_second_gear` computes those
alternatives so the trade-off is explicit and tested.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = [
    "GEARS",
    "Gear",
    "RavigneauxSet",
    "fit_second_gear",
]

Gear = Literal["1st", "2nd", "3rd", "4th", "reverse"]
GEARS: tuple[Gear, ...] = ("1st", "2nd", "3rd", "4th", "reverse")


@dataclass(frozen=True)
class RavigneauxSet:
    """An ideal Ravigneaux set given by its tooth ratios Z_R/Z_Sf and Z_R/Z_Sr."""

    ring_over_forward_sun: float = 2.393
    ring_over_reverse_sun: float = 2.094

    @property
    def rf(self) -> float:
        """Z_Sf / Z_R."""
        return 1.0 / self.ring_over_forward_sun

    @property
    def rr(self) -> float:
        """Z_Sr / Z_R."""
        return 1.0 / self.ring_over_reverse_sun

    def ratio(self, gear: Gear) -> float:
        """Overall gearset ratio omega_input / omega_ring of a gear state (Table 3)."""
        rf, rr = self.rf, self.rr
        if gear == "1st":
            return 1.0 / rf
        if gear == "2nd":
            return (rf + rr) / (rf * (1.0 + rr))
        if gear == "3rd":
            return 1.0
        if gear == "4th":
            return 1.0 / (1.0 + rr)
        if gear == "reverse":
            return -1.0 / rr
        raise ValueError(f"unknown gear {gear!r}")

    def ratios(self) -> dict[str, float]:
        return {g: self.ratio(g) for g in GEARS}

    def speeds(self, gear: Gear, omega_ring: float) -> dict[str, float]:
        """Member speeds (Sf, Sr, C, R) in a gear state for a given ring speed."""
        rf, rr = self.rf, self.rr
        w_r = omega_ring
        if gear == "1st":
            w_c = 0.0
        elif gear == "reverse":
            w_c = 0.0
        elif gear in ("2nd", "4th"):
            w_c = w_r / (1.0 + rr)   # Sr held
        elif gear == "3rd":
            w_c = w_r
        else:
            raise ValueError(f"unknown gear {gear!r}")
        w_sf = w_c + (w_r - w_c) / rf
        w_sr = w_c - (w_r - w_c) / rr
        return {"forward_sun": w_sf, "reverse_sun": w_sr, "carrier": w_c, "ring": w_r}

    def torque_split(self, gear: Gear) -> dict[str, float]:
        """Static torques on the members per unit input torque (massless set, virtual power)."""
        rf, rr = self.rf, self.rr
        if gear == "2nd":  # T_C = 0, T_Sf = 1
            lam2 = -1.0 / rf
            lam1 = -(1.0 - rf) * lam2 / (1.0 + rr)
        elif gear == "3rd":  # T_Sr = 0: lam1 = 0; input shared between Sf and C
            lam1 = 0.0
            lam2 = -1.0 / (rf + (1.0 - rf))  # T_Sf + T_C = 1
        else:
            raise ValueError("torque_split is implemented for 2nd and 3rd")
        t_sf = -rf * lam2
        t_sr = rr * lam1
        t_c = -(1.0 + rr) * lam1 - (1.0 - rf) * lam2
        t_r = lam1 + lam2
        return {"forward_sun": t_sf, "reverse_sun": t_sr, "carrier": t_c, "ring": t_r}


def fit_second_gear(target: float = 1.480, keep: Literal["1st", "reverse"] = "1st"
                    ) -> RavigneauxSet:
    """The set that gives 2nd = ``target`` while keeping the 1st (or the reverse/4th) ratio.

    Used only to show what forcing the printed 1.480 would cost; the model keeps the ideal set.
    """
    base = RavigneauxSet()
    if keep == "1st":
        rf = base.rf
        rr = (target - 1.0) * rf / (1.0 - target * rf)
        return RavigneauxSet(1.0 / rf, 1.0 / rr)
    rr = base.rr
    # target = 1/(1+rr) + rr / (rf (1+rr))  ->  rf
    rf = rr / ((1.0 + rr) * target - 1.0)
    return RavigneauxSet(1.0 / rf, 1.0 / rr)
