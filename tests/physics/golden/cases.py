"""The paper cases of the golden regression, and how one run is reduced to comparable numbers.

Every case is the paper's own run, with the dt and duration its study uses:

* Figs 3-6 (paper section 2.3, ``clutch_rig.studies.fourdof``): Fig 3 slopes 0 / +-1e-4, Fig 4
  without fluctuation and at 35.6 / 88.5 Hz x mu_static 0.13 / 0.14 / 0.15, Fig 5, Fig 6 at the
  plotted amplitude (1.2 x the 33.0 % threshold) and the two runs bracketing the threshold at the
  threshold search's dt 5e-4;
* the nominal 2-3 shift (section 3.3.1) and the Figs 13-20 runs (``clutch_rig.studies.at13``):
  Fig 13 judder (no damping, dt 5e-5), the Fig 14 pressure sweep (2.5 % at 20 ... 200 Hz, both
  curves), Fig 16 (burst, both curves), Fig 17, Fig 19 and Fig 20;
* the section 3.3 parameter files ``ros2_ws/src/clutch_rig/params/*.yaml`` as ShiftOptions:
  nominal.yaml is the nominal shift, pressure_oscillation_80hz.yaml the Fig 14 positive 80 Hz
  run, stick_slip_negative_burst.yaml Fig 19, stick_slip_positive_turbine.yaml Fig 20 (the same
  options, so they are the same cases; ``PARAM_FILES`` maps them). slip_triggered_ramp.yaml
  configures the shift controller's closed-loop ramp trigger (a ROS node), not a ShiftOptions run.

All 34 cases together take ~17 s with the interpreted engine of December 2026 on the shared
2-vCPU machine (the longest, Fig 20 with its per-step turbine command, 1.7 s), so none is marked
slow.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from clutch_rig.engine import SolverOptions, simulate
from clutch_rig.powertrain.shift import ShiftOptions, run_shift
from clutch_rig.result import SimulationResult, TransitionEvent
from clutch_rig.studies.at13 import BURST
from clutch_rig.studies.fourdof import fig4_network, fig5_network, fig6_network, fourdof_network

GOLDEN_DIR = Path(__file__).resolve().parent
DATA = GOLDEN_DIR / "golden.json"

#: section 3.3 parameter files -> the case that runs the same ShiftOptions
PARAM_FILES: dict[str, str | None] = {
    "nominal.yaml": "at13_nominal",
    "pressure_oscillation_80hz.yaml": "at13_fig14_positive_80hz",
    "stick_slip_negative_burst.yaml": "at13_fig19",
    "stick_slip_positive_turbine.yaml": "at13_fig20",
    "slip_triggered_ramp.yaml": None,  # the controller's closed-loop trigger, no ShiftOptions run
}


@dataclass(frozen=True)
class Case:
    name: str
    run: Callable[[], SimulationResult]


def _fourdof(net_fn: Callable[[], Any], dt: float, t_end: float = 1.2) -> Callable[[], Any]:
    return lambda: simulate(net_fn(), t_end, SolverOptions(dt=dt))


def _shift(**kw: Any) -> Callable[[], SimulationResult]:
    def run() -> SimulationResult:
        _, res, _ = run_shift(ShiftOptions(**kw))
        assert res is not None
        return res
    return run


def _cases() -> list[Case]:
    out: list[Case] = []
    for slope, label in ((0.0, "0"), (1e-4, "pos"), (-1e-4, "neg")):
        out.append(Case(f"fourdof_fig3_slope_{label}",
                        _fourdof(lambda s=slope: fourdof_network({"mu_slope": s}), 2e-4)))
    out.append(Case("fourdof_fig4_none", _fourdof(lambda: fig4_network(None), 2e-4)))
    for f in (35.6, 88.5):
        for mus in (0.13, 0.14, 0.15):
            out.append(Case(f"fourdof_fig4_{f}hz_mus{mus}",
                            _fourdof(lambda f=f, m=mus: fig4_network(f, mu_static=m), 2e-4)))
    out.append(Case("fourdof_fig5", _fourdof(fig5_network, 2e-4)))
    out.append(Case("fourdof_fig6_39.6pct", _fourdof(lambda: fig6_network(39.6), 2e-4)))
    for amp in (32.0, 34.0):
        out.append(Case(f"fourdof_fig6_threshold_{amp}pct",
                        _fourdof(lambda a=amp: fig6_network(a), 5e-4)))
    out.append(Case("at13_nominal", _shift()))
    for curve in ("positive", "negative"):
        out.append(Case(f"at13_fig13_{curve}", _shift(friction=curve, damping=False, dt=5e-5)))
    out.append(Case("at13_negative", _shift(friction="negative")))  # Fig 17, sweep baseline
    for curve in ("positive", "negative"):
        for f in (20, 40, 60, 80, 117, 200):
            out.append(Case(f"at13_fig14_{curve}_{f}hz",
                            _shift(friction=curve, pressure_oscillation=(2.5, float(f)))))
        out.append(Case(f"at13_fig16_{curve}", _shift(friction=curve, pressure_burst=BURST)))
    out.append(Case("at13_fig19", _shift(friction="negative", ramp_at=1.58, pressure_burst=BURST)))
    out.append(Case("at13_fig20", _shift(friction="positive", ramp_at=1.58, pressure_burst=BURST,
                                         turbine_oscillation=10.0)))
    return out


CASES: dict[str, Case] = {c.name: c for c in _cases()}


def names_to_run(target: Path, overwrite: bool, only: list[str] | None) -> list[str] | None:
    """The cases a script that writes ``target`` runs (``only``, default all), or None after
    saying on stderr why none: ``target`` exists and may not be overwritten, or a name is not a
    case."""
    import sys

    if target.exists() and not overwrite:
        print(f"{target} exists; pass --force to overwrite it", file=sys.stderr)
        return None
    names = only or list(CASES)
    unknown = sorted(set(names) - set(CASES))
    if unknown:
        print(f"unknown cases {unknown}", file=sys.stderr)
        return None
    return names


def _num(x: float) -> float | None:
    return None if math.isnan(x) else float(x)


def _event(e: TransitionEvent) -> dict[str, Any]:
    return {"time": e.time, "element": e.element, "kind": e.kind.value, "tint": _num(e.tint),
            "tst": _num(e.tst)}


def summarize(res: SimulationResult) -> dict[str, Any]:
    """What the golden file keeps of a run: events, final state, energy residual."""
    en = res.energy
    return {
        "events": [_event(e) for e in res.events],
        "t_final": float(res.t[-1]),
        "samples": int(res.t.size),
        "q": [float(v) for v in res.q[-1]],
        "omega": [float(v) for v in res.omega[-1]],
        "element_state": [int(v) for v in res.element_state[-1]],
        "element_torque": [float(v) for v in res.element_torque[-1]],
        "shaft_torque": [float(v) for v in res.shaft_torque[-1]],
        "energy_residual": float(en.residual[-1]),
        "energy_relative_error": float(en.relative_error),
        "input_work": float(en.input_work[-1]),
    }
