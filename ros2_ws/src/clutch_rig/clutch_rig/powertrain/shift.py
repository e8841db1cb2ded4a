"""The full-throttle 2-3 upshift (paper section 3.3): inputs, run, phases and events.

One function builds everything a run needs, so ``clutch-rig shift`` and the ROS sim node run the
same inputs::

    setup = build_shift(ShiftOptions(friction="negative", ramp_at=1.58))
    sim = Simulator(setup.network, setup.solver)      # C1 / B1 pressure profiles are built in
    while sim.t < setup.t_end:
        if setup.turbine_command is not None:        # only with a turbine-torque oscillation
            sim.set_override(TURBINE_INPUT, setup.turbine_command(sim.state))
        sim.advance(setup.solver.dt)
        phase = phase_of(sim.state)

Inputs (names accepted by ``Simulator.set_override``; the built-in profiles are the defaults):

* ``"C1"`` -- C1 apply pressure, Pa (force = pressure x ``A_C1``);
* ``"B1"`` -- B1 servo apply pressure, Pa (apply force = pressure x ``A_B1``);
* ``"turbine_torque"`` -- turbine torque, Nm (replaces the static torque-converter model).

:func:`run_shift` runs the shift and extracts the event times (:class:`ShiftReport`);
:func:`simulate_shift` is its run alone (the atlas worker's: it computes metrics instead).
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import IntEnum
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..engine import SimState, Simulator, SolverOptions
from ..network import Network, replace_friction
from ..profiles import Burst, Fluctuation, Profile, Sum
from ..result import SimulationResult, TransitionEvent
from ..state import ClutchState, EventKind
from .config import (
    At13Model,
    FrictionCurve,
    at13_path,
    file_key,
    load_at13,
    with_profile_overrides,
)

__all__ = [
    "B1_INPUT",
    "C1_INPUT",
    "TURBINE_INPUT",
    "Phase",
    "ShiftOptions",
    "ShiftReport",
    "ShiftSetup",
    "build_shift",
    "closest_approach",
    "parse_burst",
    "parse_oscillation",
    "phase_of",
    "run_shift",
    "shift_report",
    "simulate_shift",
]

C1_INPUT = "C1"
B1_INPUT = "B1"
TURBINE_INPUT = "turbine_torque"


class Phase(IntEnum):
    """Gear / shift phase of the 2-3 upshift (codes usable in messages)."""

    SECOND = 0    # B1 holds, C1 carries no torque
    TORQUE = 1    # B1 holds, C1 slips carrying torque: output torque changes
    INERTIA = 2   # B1 slips or is released, C1 slips: ratio changes
    THIRD = 3     # C1 stuck, B1 released / slipping: 1:1
    NEUTRAL = 4   # neither element transmits (C1 and B1 open)
    TIE_UP = 5    # C1 and B1 both stuck (not reached in a normal shift)


def phase_of(state: SimState, c1: str = C1_INPUT, b1: str = B1_INPUT) -> Phase:
    """Phase from the two shift elements' states in a :class:`~clutch_rig.engine.SimState`.

    Pure function of the current state (a band that re-sticks for a moment early in the inertia
    phase reads as TORQUE for that moment).
    """
    c = state.element(c1).state
    b = state.element(b1).state
    if c is ClutchState.STUCK:
        return Phase.TIE_UP if b is ClutchState.STUCK else Phase.THIRD
    if b is ClutchState.STUCK:
        return Phase.TORQUE if c is ClutchState.SLIPPING else Phase.SECOND
    if c is ClutchState.SLIPPING:
        return Phase.INERTIA
    return Phase.INERTIA if b is ClutchState.SLIPPING else Phase.NEUTRAL


def parse_oscillation(text: str) -> tuple[float, float]:
    """``"2.5@80"`` -> (2.5 %, 80 Hz)."""
    try:
        a, f = text.split("@")
        return float(a), float(f)
    except ValueError as exc:
        raise ValueError(f"expected AMP_PCT@HZ, got {text!r}") from exc


def parse_burst(text: str) -> tuple[float, float, float, float]:
    """``"200@80:1.05:0.25"`` -> (200 kPa, 80 Hz, t0 1.05 s, duration 0.25 s)."""
    try:
        amp, rest = text.split("@")
        f, t0, dur = rest.split(":")
        return float(amp), float(f), float(t0), float(dur)
    except ValueError as exc:
        raise ValueError(f"expected KPA@HZ:T0:DURATION, got {text!r}") from exc


@dataclass(frozen=True)
class ShiftOptions:
    """Options of one 2-3 shift (the CLI flags of ``clutch-rig shift``).

    pressure_oscillation: (amplitude %, Hz) constant fluctuation of the C1 apply pressure;
    pressure_burst: (kPa, Hz, t0 s, duration s) transient oscillation added to it (Fig 15);
    ramp_at: time of the final C1 apply ramp (default the YAML's 1.28 s);
    turbine_oscillation: % amplitude of a turbine-torque oscillation at the turbine's rotating
    speed, T = T_tc (1 + a sin(theta_turbine)) (Fig 20);
    dt: physics step (s); event_tol: event location tolerance (s).
    """

    friction: Literal["positive", "negative"] = "positive"
    damping: bool = True
    pressure_oscillation: tuple[float, float] | None = None
    pressure_burst: tuple[float, float, float, float] | None = None
    ramp_at: float | None = None
    turbine_oscillation: float | None = None
    t_end: float = 2.5
    dt: float = 1e-4
    event_tol: float = 1e-7
    tint_method: Literal["exact", "paper"] = "exact"
    record: bool = True
    config: str | None = None
    overrides: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class ShiftSetup:
    network: Network
    model: At13Model
    solver: SolverOptions
    t_end: float
    inputs: Mapping[str, Profile]     # the built-in C1 / B1 pressure profiles (Pa)
    turbine_command: Callable[[SimState], float] | None  # per-step turbine torque, or None
    options: ShiftOptions


def build_shift(options: ShiftOptions | None = None, *, cache: bool = False) -> ShiftSetup:
    """Network, input profiles and solver options of a 2-3 shift (see module docstring).

    ``cache``: take the loaded model (``load_at13`` of the file, curve, damping and overrides)
    from this process' cache of recent ones (:func:`_cached_model`) -- for a sweep whose points
    differ only in what is applied after it (pressure oscillation or burst, solver options,
    ``t_end``); the setup is the same either way."""
    o = options or ShiftOptions()
    ov = dict(o.overrides)
    if o.ramp_at is not None:
        ov["C1_t_ramp"] = float(o.ramp_at)
    model = (_cached_model(o.config, o.friction, o.damping, ov) if cache else
             load_at13(o.config, friction=o.friction, damping=o.damping, overrides=ov))
    net = model.network
    c1 = net.friction(C1_INPUT)
    prof: Profile = c1.normal_force
    if o.pressure_oscillation is not None:
        amp, f = o.pressure_oscillation
        prof = Fluctuation(prof, float(amp), float(f))
    if o.pressure_burst is not None:
        kpa, f, t0, dur = o.pressure_burst
        prof = Sum((prof, Burst(1e3 * float(kpa), float(f), float(t0), float(dur))))
    if prof is not c1.normal_force:
        net = replace_friction(net, C1_INPUT, normal_force=prof)
        model = At13Model(net, model.converter, model.vehicle, model.gearset, model.data,
                          model.friction, model.params)
    cmd: Callable[[SimState], float] | None = None
    if o.turbine_oscillation:
        cmd = _turbine_oscillation(model, float(o.turbine_oscillation))
    solver = SolverOptions(dt=o.dt, event_tol=o.event_tol, tint_method=o.tint_method,
                           record=o.record)
    inputs = {C1_INPUT: net.friction(C1_INPUT).normal_force,
              B1_INPUT: net.friction(B1_INPUT).normal_force}
    return ShiftSetup(net, model, solver, o.t_end, inputs, cmd, o)


_MODELS: OrderedDict[tuple[Any, ...], At13Model] = OrderedDict()
_MODELS_MAX = 8


def _cached_model(config: str | None, friction: FrictionCurve, damping: bool,
                  overrides: Mapping[str, float]) -> At13Model:
    """``load_at13(config, friction=..., damping=..., overrides=...)``, kept per process for the
    last :data:`_MODELS_MAX` keys: the file's :func:`.config.file_key` (device, inode, size,
    modification time: the key of the parse cache of :mod:`.config`), the curve, the damping
    flag and the overrides (each value by type and ``repr``, so -0.0 and 0.0 or 1 and 1.0 are
    different keys).  The model is a pure function of those; it is shared, and nothing of a
    setup changes it (``build_shift`` makes new networks for the pressure profiles).  A key not
    kept is first
    derived from the last kept model of the same file, curve and damping
    (:func:`.config.with_profile_overrides`: when the overrides change only parameters that the
    pressure profiles read, e.g. ``C1_slope`` or ``C1_t_ramp``, only those profiles are built
    again), else loaded."""
    p = Path(config) if config is not None else at13_path()
    try:
        st = p.stat()
    except OSError:  # load_at13 refuses it with its own error
        return load_at13(config, friction=friction, damping=damping, overrides=overrides)
    base = (*file_key(st), friction, bool(damping))
    key = (*base, tuple(sorted((k, type(v).__name__, repr(v)) for k, v in overrides.items())))
    hit = _MODELS.get(key)
    if hit is not None:
        _MODELS.move_to_end(key)
        return hit
    near = next((m for k, m in reversed(_MODELS.items()) if k[:len(base)] == base), None)
    model = None if near is None else with_profile_overrides(near, config, damping, overrides)
    if model is None:
        model = load_at13(config, friction=friction, damping=damping, overrides=overrides)
    _MODELS[key] = model
    while len(_MODELS) > _MODELS_MAX:
        _MODELS.popitem(last=False)
    return model


def _turbine_oscillation(model: At13Model, pct: float) -> Callable[[SimState], float]:
    src = model.network.source(TURBINE_INPUT).model
    i = model.network.index("turbine")
    a = 0.01 * pct

    def command(state: SimState) -> float:
        w = float(state.omega[i])
        return float(src(w)) * (1.0 + a * math.sin(float(state.q[i])))

    return command


# ------------------------------------------------------------------------------ running -------

@dataclass(frozen=True)
class ShiftReport:
    torque_phase_start: float | None
    inertia_phase_start: float | None
    first_lock: float | None
    lockup: float | None
    stick_slip_events: tuple[TransitionEvent, ...]
    c1_break_aways: int
    closest_approach: Mapping[str, float] | None
    wall_time: float
    options: ShiftOptions
    band_first_slip: float | None = None

    def to_dict(self) -> dict[str, Any]:
        o = self.options
        return {
            "torque_phase_start": self.torque_phase_start,
            "inertia_phase_start": self.inertia_phase_start,
            "band_first_slip": self.band_first_slip,
            "first_lock": self.first_lock,
            "lockup": self.lockup,
            "stick_slip": [e.to_dict() for e in self.stick_slip_events],
            "c1_break_aways_after_first_lock": self.c1_break_aways,
            "closest_approach": dict(self.closest_approach) if self.closest_approach else None,
            "wall_time_s": self.wall_time,
            "real_time_factor": (o.t_end / self.wall_time) if self.wall_time > 0 else None,
            "options": {
                "friction": o.friction, "damping": o.damping,
                "pressure_oscillation": o.pressure_oscillation,
                "pressure_burst": o.pressure_burst, "ramp_at": o.ramp_at,
                "turbine_oscillation": o.turbine_oscillation, "t_end": o.t_end, "dt": o.dt,
                "event_tol": o.event_tol, "tint_method": o.tint_method,
            },
        }


def closest_approach(result: SimulationResult, element: str = C1_INPUT,
                     after: float = 0.0) -> dict[str, float] | None:
    """Smallest holding margin Tst - |Tint| of a stuck element (and where), from the samples."""
    j = result.element(element)
    stuck = (result.element_state[:, j] == int(ClutchState.STUCK)) & (result.t >= after)
    if not stuck.any():
        return None
    margin = np.where(stuck, result.tst[:, j] - np.abs(np.nan_to_num(result.tint[:, j])), np.inf)
    k = int(np.argmin(margin))
    return {"time": float(result.t[k]), "margin": float(margin[k]),
            "tint": float(result.tint[k, j]), "tst": float(result.tst[k, j]),
            "ratio": float(abs(result.tint[k, j]) / result.tst[k, j])}


def shift_report(events: tuple[TransitionEvent, ...] | list[TransitionEvent],
                 result: SimulationResult | None, wall: float, options: ShiftOptions
                 ) -> ShiftReport:
    ev = list(events)
    tp = next((e.time for e in ev if e.element == C1_INPUT and e.kind == EventKind.CLOSE), None)
    # inertia phase: the band starts to slip *forwards* (the upshift direction, Tint > 0) or is
    # released; a backward slip (the 2nd-gear reaction exceeding the de-energized capacity
    # before C1 has taken the torque over: a flare) is reported as band_first_slip only
    after = [e for e in ev if e.element == B1_INPUT and (tp is None or e.time >= tp)]
    ip = next((e.time for e in after if (e.kind == EventKind.BREAK_AWAY and e.tint > 0)
               or e.kind == EventKind.OPEN), None)
    b1_first = next((e.time for e in after if e.kind == EventKind.BREAK_AWAY), None)
    c1_locks = [e for e in ev if e.element == C1_INPUT and e.kind == EventKind.LOCK]
    first = c1_locks[0].time if c1_locks else None
    last_c1 = [e for e in ev if e.element == C1_INPUT and e.kind in
               (EventKind.LOCK, EventKind.BREAK_AWAY, EventKind.OPEN)]
    lockup = last_c1[-1].time if last_c1 and last_c1[-1].kind == EventKind.LOCK else None
    ss = tuple(e for e in ev if e.kind in (EventKind.LOCK, EventKind.BREAK_AWAY,
                                           EventKind.REVERSAL))
    nb = sum(1 for e in ev if e.element == C1_INPUT and e.kind == EventKind.BREAK_AWAY
             and first is not None and e.time >= first)
    ca = closest_approach(result) if result is not None else None
    return ShiftReport(tp, ip, first, lockup, ss, nb, ca, wall, options, b1_first)


def simulate_shift(options: ShiftOptions | None = None,
                   progress: Callable[[float], None] | None = None, *, cache: bool = False
                   ) -> tuple[Simulator, ShiftSetup, float]:
    """Build and run one shift: the simulator at ``t_end`` (its events, its recording), the
    setup it ran, and the wall time of the run (s).  :func:`run_shift` adds the result and the
    report; the atlas worker takes the result itself (``Simulator.result(energy=False)``) and
    computes its metrics instead of the report (and builds with ``cache``: see
    :func:`build_shift`)."""
    setup = build_shift(options, cache=cache)
    sim = Simulator(setup.network, setup.solver)
    t0 = time.perf_counter()
    if setup.turbine_command is None:
        sim.advance(setup.t_end, progress)
    else:
        # the turbine torque depends on the turbine's angle and speed (the state), not on time:
        # it cannot be a time program of the input plan, so it is commanded per step
        dt = setup.solver.dt
        n = round(setup.t_end / dt)
        for k in range(n):
            sim.set_override(TURBINE_INPUT, setup.turbine_command(sim.state))
            sim.advance(dt)
            if progress is not None and (k & 255) == 0:
                progress(sim.t)
    return sim, setup, time.perf_counter() - t0


def run_shift(options: ShiftOptions | None = None, progress: Callable[[float], None] | None = None,
              energy: bool = True) -> tuple[ShiftReport, SimulationResult | None, Simulator]:
    """Run one shift; returns the report, the recorded result (None if not recording) and the
    simulator (for its final state).

    ``energy=False`` builds the result without the energy bookkeeping
    (``Simulator.result(energy=False)``: the same arrays bit for bit, the energy terms NaN)."""
    sim, setup, wall = simulate_shift(options, progress)
    result = sim.result(energy=energy) if setup.solver.record else None
    return shift_report(sim.events, result, wall, setup.options), result, sim
