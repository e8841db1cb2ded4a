"""Modal analysis of the 13-DOF powertrain in any gear state (paper section 3.1, Table 5).

Gear states (lock configurations of the two shift elements):

==========  ==============  =========================================================
state       stuck           meaning
==========  ==============  =========================================================
``2``       B1              2nd gear / torque phase (C1 slides; its slope term couples
                            drum 2 and hub 3 when a slope and a normal force are given)
``inertia`` --              inertia phase: B1 and C1 both slide
``3``       C1              3rd gear (B1 released)
==========  ==============  =========================================================

The paper's Table 5 analysis: 2nd gear, mu' = 0, no damping.  Its stability analysis adds the C1
slope term ``g = mu' Ns Rm F`` to the damping matrix (eq 25) with every other damper removed and
lists the modes that a negative slope destabilises.  :func:`gear_modes` does both through the
engine's :func:`~clutch_rig.stability.modal_analysis`; ``F`` defaults to the C1 force at the end
of the torque phase of the nominal profile (``C1_p_tp * A_C1``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ..friction import LinearMu
from ..network import replace_friction
from ..stability import ModalAnalysis, Mode, modal_analysis
from .config import At13Model, load_at13

__all__ = ["GEAR_STATES", "PAPER_TABLE5", "GearModes", "gear_modes", "match_table5"]

GearState = Literal["2", "inertia", "3"]
GEAR_STATES: Mapping[str, frozenset[str]] = {
    "2": frozenset({"B1"}),
    "inertia": frozenset(),
    "3": frozenset({"C1"}),
}

#: Table 5 (2nd gear, mu' = 0, no damping): frequency (Hz) and the paper's mode description
PAPER_TABLE5: tuple[tuple[float, str], ...] = (
    (1.3, "local: differential to tyres"),
    (7.0, "global: driveline shuffle"),
    (28.5, "local: tyres"),
    (28.6, "mainly local: tyres, some global"),
    (117.0, "mainly local: C1 clutch hub, some transmission"),
    (195.0, "semi-global: turbine to differential"),
    (553.0, "semi-global: turbine to differential"),
)
#: paper section 3.1: made unstable by a negative C1 slope / staying stable
PAPER_UNSTABLE_HZ = (553.0, 195.0, 117.0, 28.6, 7.0)
PAPER_STABLE_HZ = (28.5, 1.3)


@dataclass(frozen=True)
class GearModes:
    gear: str
    stuck: frozenset[str]
    friction_slope: float | None
    clutch_force: float
    coupling: float          # g (Nms/rad) of C1, 0 without slope
    damping: bool
    analysis: ModalAnalysis

    @property
    def modes(self) -> tuple[Mode, ...]:
        return self.analysis.oscillatory()

    def real_part(self, mode: Mode) -> float:
        """The unrounded real part of a mode (the engine rounds |real| < 1e-7 max|lambda| to 0,
        which hides the weak -- but genuine -- instability of modes with a small C1 share)."""
        ev = np.linalg.eigvals(self.analysis.model.A)
        ev = ev[ev.imag > 0]
        if ev.size == 0:
            return mode.real
        return float(ev[int(np.argmin(np.abs(ev.imag - mode.imag)))].real)

    def is_unstable(self, mode: Mode) -> bool:
        re = self.real_part(mode)
        return re > 1e-9 * max(1.0, abs(mode.eigenvalue))

    def unstable(self) -> tuple[Mode, ...]:
        return tuple(m for m in self.modes if self.is_unstable(m))

    def to_dict(self) -> dict[str, Any]:
        return {
            "gear": self.gear, "stuck": sorted(self.stuck),
            "friction_slope": self.friction_slope, "clutch_force": self.clutch_force,
            "g": self.coupling, "damping": self.damping,
            "modes": [{"frequency_hz": m.frequency_hz, "real": self.real_part(m),
                       "imag": m.imag,
                       "damping_ratio": -self.real_part(m) / max(abs(m.eigenvalue), 1e-300),
                       "unstable": self.is_unstable(m),
                       "shares": {k: v for k, v in m.shares.items()}} for m in self.modes],
            "unstable_hz": [m.frequency_hz for m in self.unstable()],
            "rigid_body_modes": sum(1 for m in self.analysis.modes
                                    if abs(m.eigenvalue) < 1e-9 and m.imag == 0.0),
        }


def gear_modes(gear: str = "2", friction_slope: float | None = None,
               clutch_force: float | None = None, damping: bool = False,
               model: At13Model | None = None, curve: Literal["positive", "negative"] | None = None,
               slip: float | None = None) -> GearModes:
    """Modes of the powertrain in ``gear`` (``"2"``, ``"inertia"``, ``"3"``).

    ``friction_slope`` (s/rad) replaces C1's curve by eq 10 with that slope; ``curve`` instead
    linearises a Fig 9 curve at ``slip`` (default: the initial 2nd-gear slip).  ``damping``
    keeps the Table 4 dampers (the paper removes them for Table 5 and the slope analysis).
    """
    if gear not in GEAR_STATES:
        raise ValueError(f"unknown gear state {gear!r} (choose from {sorted(GEAR_STATES)})")
    stuck = GEAR_STATES[gear]
    m = model or load_at13(friction=curve or "positive")
    net = m.network
    p = m.params
    F = float(clutch_force) if clutch_force is not None else p["C1_p_tp"] * p["A_C1"]
    w0 = dict(net.initial.omega)
    s0 = slip if slip is not None else (w0.get("drum", 0.0) - w0.get("c1_hub", 0.0))
    use_slope = friction_slope is not None or curve is not None
    if friction_slope is not None:
        net = replace_friction(net, "C1", friction=LinearMu(0.13, float(friction_slope)))
    forces: dict[str, float] = {"C1": F if use_slope and "C1" not in stuck else 0.0}
    if "B1" not in stuck:
        forces["B1"] = 0.0   # released band: no slope term
    ma = modal_analysis(net, stuck, slip={"C1": s0, "B1": 1.0}, normal_force=forces,
                        include_damping=damping)
    g = float(ma.model.g.get("C1", 0.0))
    return GearModes(gear, stuck, friction_slope, forces["C1"], g, damping, ma)


def match_table5(gm: GearModes) -> list[dict[str, Any]]:
    """Our modes beside Table 5, matched in order of frequency (both lists sorted)."""
    ours = sorted(gm.modes, key=lambda x: x.frequency_hz)
    out = []
    for i, (f_paper, desc) in enumerate(PAPER_TABLE5):
        if i >= len(ours):
            break
        mo = ours[i]
        top = sorted(mo.shares.items(), key=lambda kv: -kv[1])[:3]
        out.append({"paper_hz": f_paper, "paper_mode": desc, "model_hz": mo.frequency_hz,
                    "deviation_pct": 100.0 * (mo.frequency_hz / f_paper - 1.0),
                    "top_shares": dict(top)})
    return out
