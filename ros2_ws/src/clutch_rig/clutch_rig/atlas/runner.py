"""One atlas point: a pure function of its configuration (JSON text) -> one table row.

``run_point`` never raises for a bad point: divergence, an invalid parameter or any other error
becomes a row with ``status`` and ``error`` (metrics NaN).  Only ``wall_time`` depends on the
machine.
"""

from __future__ import annotations

import json
import math
import time
from typing import Any

__all__ = ["STATUSES", "failed_row", "run_point", "run_points", "warm_up"]

#: ok | diverged (SolverDivergence) | invalid (bad parameter value) | error (anything else) |
#: crashed (the worker process died while running the point)
STATUSES = ("ok", "diverged", "invalid", "error", "crashed")


def failed_row(config: str, status: str, error: str, wall: float = math.nan) -> dict[str, Any]:
    from ..metrics import METRIC_NAMES

    return {"metrics": dict.fromkeys(METRIC_NAMES, math.nan), "events": [], "status": status,
            "error": error, "wall_time": wall, "config": config}


def _events(events: Any) -> list[dict[str, Any]]:
    return [{"time": float(e.time), "element": str(e.element), "kind": str(e.kind.value),
             "tint": float(e.tint), "tst": float(e.tst)} for e in events]


def _trace(sim: Any, roles: Any, area: float | None) -> Any:
    """The metric trace of a recorded run: from the recorded rows (:mod:`.trace`: the values
    of the result's trace, built without the result), else from ``result(energy=False)`` (no
    metric reads the energy terms)."""
    from ..metrics import trace_from_result
    from .trace import recorded_trace

    tr = recorded_trace(sim, roles, area)
    if tr is None:
        tr = trace_from_result(sim.result(energy=False), roles, area, only_roles=True)
    return tr


def _run_shift(opts: dict[str, Any], sets: dict[str, float]) -> tuple[Any, Any]:
    from ..metrics import AT13_ROLES, Roles, friction_area
    from ..powertrain.shift import ShiftOptions, simulate_shift

    po = opts.get("pressure_oscillation")
    pb = opts.get("pressure_burst")
    so = ShiftOptions(
        friction=opts["friction"], damping=bool(opts["damping"]),
        pressure_oscillation=None if po is None else (po["amplitude_pct"], po["frequency_hz"]),
        pressure_burst=None if pb is None else (pb["kpa"], pb["frequency_hz"], pb["t0"],
                                                pb["duration"]),
        ramp_at=opts["ramp_at"], turbine_oscillation=opts["turbine_oscillation"],
        t_end=float(opts["t_end"]), dt=float(opts["dt"]), event_tol=float(opts["event_tol"]),
        tint_method=opts["tint"], record=True, overrides=sets)
    sim, _setup, _wall = simulate_shift(so, cache=True)  # the model of equal points shared
    net = sim.network
    roles = Roles(**{**AT13_ROLES.__dict__,
                     "wheel_radius": float(sets.get("r_w", AT13_ROLES.wheel_radius or 0.31))})
    area = friction_area(net.friction(roles.oncoming).geometry)
    return sim.events, _trace(sim, roles, area)


def _run_fourdof(opts: dict[str, Any], sets: dict[str, float]) -> tuple[Any, Any]:
    from ..engine import Simulator, SolverOptions
    from ..metrics import FOURDOF_ROLES, friction_area
    from ..studies.fourdof import fig4_network

    po = opts.get("pressure_oscillation")
    if po is None:
        net = fig4_network(None, overrides=sets)
    else:
        net = fig4_network(po["frequency_hz"], po["amplitude_pct"], overrides=sets)
    so = SolverOptions(dt=float(opts["dt"]), event_tol=float(opts["event_tol"]),
                       tint_method=opts["tint"])
    sim = Simulator(net, so)
    sim.advance(float(opts["t_end"]))
    area = friction_area(net.friction(FOURDOF_ROLES.oncoming).geometry)
    return sim.events, _trace(sim, FOURDOF_ROLES, area)


def run_point(config: str) -> dict[str, Any]:
    """Run the point described by ``config`` (canonical JSON, :mod:`clutch_rig.atlas.point`)."""
    from ..errors import ConfigError, InputValidationError, SolverDivergence

    t0 = time.perf_counter()
    try:
        cfg = json.loads(config)
        from ..metrics import MetricOptions, shift_metrics

        opts, sets = cfg["options"], cfg["set"]
        po = opts.get("pressure_oscillation")
        mopts = MetricOptions(**cfg["metrics"],
                              forcing_hz=None if po is None else float(po["frequency_hz"]))
        run = _run_shift if cfg["model"] == "shift" else _run_fourdof
        events, trace = run(opts, sets)
        metrics = shift_metrics(trace, mopts)
        return {"metrics": metrics, "events": _events(events), "status": "ok", "error": None,
                "wall_time": time.perf_counter() - t0, "config": config}
    except SolverDivergence as exc:
        return failed_row(config, "diverged", _one_line(exc), time.perf_counter() - t0)
    except (ConfigError, InputValidationError, ValueError, KeyError, TypeError) as exc:
        return failed_row(config, "invalid", _one_line(exc), time.perf_counter() - t0)
    except Exception as exc:  # a point's failure is a row, never the sweep's crash
        return failed_row(config, "error", _one_line(exc), time.perf_counter() - t0)


def run_points(configs: list[str]) -> list[dict[str, Any]]:
    """:func:`run_point` of each configuration, in order (one Dask task of several points)."""
    return [run_point(c) for c in configs]


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}"[:2000]


def warm_up() -> None:
    """Load (or compile) the engine's compiled kernel and the model files once: a 10 ms 4-DOF
    run and a 10 ms shift.  The pool's fork server calls this before forking its workers
    (:mod:`clutch_rig.atlas.warm`), so no worker pays the JIT load on its first point."""
    from .point import canonical_json

    for model, opts in (("fourdof", {"t_end": 0.01, "dt": 1e-3, "event_tol": 1e-9,
                                      "tint": "exact", "pressure_oscillation": None}),
                        ("shift", {"friction": "positive", "damping": True, "ramp_at": None,
                                   "turbine_oscillation": None, "t_end": 0.01, "dt": 1e-4,
                                   "event_tol": 1e-6, "tint": "exact",
                                   "pressure_oscillation": None, "pressure_burst": None})):
        run_point(canonical_json({"model": model, "options": opts, "set": {}, "metrics": {}}))
