"""The simulation engine: an exponential integrator with exactly located stick-slip events.

Within one lock configuration the driveline is linear, ``X' = A X + B u(t, X)`` with
``X = [q; omega]`` and ``u`` the source torques and the sliding friction torques.  Each step
propagates the linear part exactly (matrix exponential, cached per configuration and step size)
and treats ``u`` with a first-order hold and a predictor-corrector (PEC: predictor with ``u``
frozen, ``u1`` evaluated at the predicted state, corrector with the linear ramp ``u0 -> u1``):
second order in ``h`` for slip- or speed-dependent inputs, exact for inputs constant over a step
(e.g. the locked 4-DOF system, or the Fig 3 runs with mu' = 0) and unconditionally stable for stiff
shafts.

Events are located inside a step, never decided by if-branches inside a right-hand side:

* LOCK: the slip of a sliding element crosses zero (sign change at the step end, or a dip found by
  cubic Hermite interpolation of slip and its derivative) -- the crossing time is found by a
  safeguarded secant / bisection on exact partial steps (``Phi(tau)`` computed on demand) to
  ``SolverOptions.event_tol``; then the element locks if the exact constraint torque of the new
  configuration satisfies ``|Tint| <= Tst``, else it slips through in the direction of ``Tint``
  (REVERSAL if that direction is new);
* BREAK_AWAY: ``|Tint| - Tst`` of a stuck element crosses zero, located the same way; the element
  then slides in the direction ``sgn(Tint)`` (torque flow).  A freshly broken-away element is not
  re-locked until its slip has grown past ``arm_slip`` (no chattering at the boundary);
* OPEN / CLOSE: the normal force crosses zero (located on the force profile itself).

Several elements locking at the same instant are resolved together: the new stuck set is
accepted when every member satisfies ``|Tint| <= Tst`` in the joint configuration, otherwise the
worst violator slips and the rest are re-checked.

``tint_method="paper"`` replaces the exact constraint torque by the paper's estimate (eqs 19-20,
mean of the left- and right-hand-side balances with the previous step's acceleration), checked
once per step as the paper does.  The dynamics while stuck are the exact locked equations in both
modes.
"""

from __future__ import annotations

import bisect
import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .assembly import Assembly, Propagator, assemble, propagator
from .divergence import DEFAULT_SPEED_LIMIT, divergence
from .errors import ConfigError, InputValidationError, SolverDivergence, UnknownElementError
from .friction import (
    BandGeometry,
    ClutchGeometry,
    ConstantMu,
    LinearMu,
    TabulatedMu,
    friction_slope,
)
from .network import Network, SpeedTable
from .profiles import Constant, PiecewiseLinear
from .result import EnergyTerms, SimulationResult, TransitionEvent
from .state import ClutchState, EventKind, next_state

__all__ = [
    "ElementSnapshot",
    "SimState",
    "Simulator",
    "SolverOptions",
    "initial_state",
    "simulate",
]

OPEN, SLIPPING, STUCK = int(ClutchState.OPEN), int(ClutchState.SLIPPING), int(ClutchState.STUCK)
_CLUTCH_STATE = {int(c): c for c in ClutchState}


def _frozen(cls: type, fields: dict) -> object:
    """An instance of the frozen dataclass ``cls`` (no ``__post_init__``) with the given field
    values, without the per-field ``object.__setattr__`` of the generated ``__init__`` (the
    snapshots of ``Simulator.state`` are built in the real-time loop)."""
    obj: object = object.__new__(cls)
    obj.__dict__.update(fields)
    return obj


@dataclass(frozen=True)
class SolverOptions:
    """Step options of the physics core.

    dt: fixed step (s); event_tol: event-time tolerance (s); tint_method: "exact" (Lagrange
    multiplier) or "paper" (eqs 19-20 estimate); arm_slip: slip (rad/s) an element must reach
    after break-away before it may lock again; energy_limit: stored energy (J) above which the
    run is declared divergent (None: 1e6 x the initial energy + 1e9 J); speed_limit: |omega|
    (rad/s) beyond which the run is declared divergent; record: keep samples. Both limits are
    checked every 128 steps and at the end of every ``advance``, see :mod:`clutch_rig.divergence`.
    """

    dt: float = 5e-4
    event_tol: float = 1e-9
    tint_method: Literal["exact", "paper"] = "exact"
    arm_slip: float = 1e-7
    energy_limit: float | None = None
    speed_limit: float = DEFAULT_SPEED_LIMIT
    record: bool = True
    max_event_iterations: int = 60
    input_hold: Literal["quadratic", "linear"] = "quadratic"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ConfigError("SolverOptions.dt must be > 0")
        if not (self.event_tol > 0):
            raise ConfigError("SolverOptions.event_tol must be > 0")
        if not (self.speed_limit > 0):
            raise ConfigError("SolverOptions.speed_limit must be > 0")
        if self.energy_limit is not None and not (self.energy_limit > 0):
            raise ConfigError("SolverOptions.energy_limit must be > 0")
        if self.tint_method not in ("exact", "paper"):
            raise ConfigError("SolverOptions.tint_method must be 'exact' or 'paper'")
        if self.input_hold not in ("quadratic", "linear"):
            raise ConfigError("SolverOptions.input_hold must be 'quadratic' or 'linear'")


@dataclass(frozen=True)
class ElementSnapshot:
    name: str
    state: ClutchState
    slip: float
    torque: float  # transmitted a -> b (Nm)
    tst: float  # holding torque (Nm)
    tint: float  # shearing / constraint torque while stuck (NaN otherwise)
    normal_force: float  # N
    mu: float  # sliding coefficient at the current slip


@dataclass(frozen=True)
class SimState:
    """Read-only snapshot of the simulator (copies of the arrays)."""

    t: float
    coordinate_names: tuple[str, ...]
    q: np.ndarray
    omega: np.ndarray
    alpha: np.ndarray
    shaft_names: tuple[str, ...]
    shaft_torque: np.ndarray
    source_torque: np.ndarray
    elements: tuple[ElementSnapshot, ...]
    stuck: frozenset[str]

    def element(self, name: str) -> ElementSnapshot:
        for e in self.elements:
            if e.name == name:
                return e
        raise UnknownElementError(f"unknown friction element {name!r}")


def initial_state(asm: Assembly) -> np.ndarray:
    """Initial X = [q; omega] of a network: speeds and angles from ``initial``, then (if
    ``equilibrium_mu`` is given) shaft twists for quasi-static equilibrium of the sliding system
    at those constant coefficients and t = 0 inputs (uniform acceleration of every elastic
    subsystem, no oscillation)."""
    net = asm.network
    n = asm.n
    q = np.zeros(n)
    w = np.zeros(n)
    for name, v in net.initial.omega:
        w[net.index(name)] = v
    for name, v in net.initial.angle:
        q[net.index(name)] = v
    if net.initial.equilibrium_mu:
        mus = dict(net.initial.equilibrium_mu)
        stuck = frozenset(net.initial.stuck)
        cfg = asm.configuration(stuck)
        u = np.zeros(asm.m)
        for j, s in enumerate(net.sources):
            val = s.model(w[net.index(s.node)]) if isinstance(s.model, SpeedTable) else s.model(0.0)
            u[j] = s.gain * val
        for j, e in enumerate(net.frictions):
            if e.name in stuck:
                continue
            slip = w[net.index(e.a)] - (0.0 if e.b is None else w[net.index(e.b)])
            mu = mus.get(e.name, e.friction(abs(slip)))
            d = 1.0 if slip >= 0 else -1.0
            u[asm.n_sources + j] = d * e.geometry.capacity(mu, e.force(0.0), d)
        T = cfg.T
        f = T.T @ (asm.S @ u - asm.C @ w)
        Kr, Mr = cfg.Kr, cfg.Mr
        # rigid (zero-stiffness) directions of the reduced system carry the mean acceleration
        evals, evecs = np.linalg.eigh(Kr)
        tol = 1e-9 * max(float(np.max(np.abs(evals))), 1e-300)
        R = evecs[:, np.abs(evals) <= tol]
        if R.shape[1]:
            a = np.linalg.solve(R.T @ Mr @ R, R.T @ f)
            resid = f - Mr @ R @ a
        else:
            resid = f
        z = np.linalg.lstsq(Kr, resid, rcond=None)[0]
        q = q + T @ z
    return np.concatenate([q, w])


class _Elem:
    """Precomputed per-element data for the hot loop."""

    __slots__ = ("area", "b", "capacity", "cf", "col", "dcap", "friction", "hold", "ia", "ib",
                 "mu_s", "mu_tab", "name", "pa", "pb", "profile", "pwl", "qa", "qb", "xa", "xb")

    def __init__(self, asm: Assembly, j: int) -> None:
        e = asm.network.frictions[j]
        self.name = e.name
        self.ia = asm.network.index(e.a)
        self.ib = -1 if e.b is None else asm.network.index(e.b)
        # the speeds' positions in X = [q; omega]
        self.xa = asm.n + self.ia
        self.xb = -1 if self.ib < 0 else asm.n + self.ib
        self.col = asm.n_sources + j
        self.capacity = e.geometry.capacity
        self.dcap = e.geometry.dcapacity_dmu
        self.friction = e.friction
        # a holding torque below the sliding torque at zero slip has no consistent stuck or
        # sliding state (Zeno chatter); the static coefficient is taken as >= mu(0)
        self.mu_s = max(e.static_mu, e.friction(0.0))
        self.profile = e.normal_force
        self.area = e.area
        # data of the common models for the inlined evaluation in Simulator._inputs_pair
        # (exactly PiecewiseLinear.__call__, TabulatedMu.__call__, ClutchGeometry.capacity)
        p = e.normal_force
        self.pwl = ((p.times, p.values, p._dv, p._dt, p._lo, p._hi)  # type: ignore[attr-defined]
                    if type(p) is PiecewiseLinear else None)
        f = e.friction
        self.mu_tab = ((f.slip, f.mu, f._dy, f._dx, f._lo, f._hi)  # type: ignore[attr-defined]
                       if type(f) is TabulatedMu else None)
        g = e.geometry
        self.cf = g._factor if type(g) is ClutchGeometry else None  # type: ignore[attr-defined]
        # holding torque capacity(mu_s, F, d) for F > 0 as coefficients of F (the factors
        # capacity() computes per call): clutch (factor mu_s) F; band r F (e^{mu_s beta} - 1)
        # energized, r F (1 - e^{-mu_s beta}) not
        self.hold: tuple[float, float, float, float] | None = None
        if type(g) is ClutchGeometry:
            self.hold = (0.0, g._factor * self.mu_s, 0.0, 0.0)  # type: ignore[attr-defined]
        elif type(g) is BandGeometry:
            self.hold = (g.energizing_direction, g.radius, math.exp(self.mu_s * g.wrap_angle) - 1.0,
                         1.0 - math.exp(-self.mu_s * g.wrap_angle))
        # positions of the element's nodes in the engine's list of input-relevant speeds
        # [predicted (pa, pb); midpoint (qa, qb)]
        self.pa = self.pb = self.qa = self.qb = -1


class Simulator:
    """Stateful stepper of a network (the real-time node drives this).

    ``advance(dt)`` integrates by ``dt`` (in steps of ``options.dt``), locating every transition
    inside and returning the events; ``state`` is a read-only snapshot; ``set_override(name,
    value)`` replaces an input profile by a constant from the next step on (None restores it);
    ``result()`` returns the recorded :class:`SimulationResult`.
    """

    def __init__(self, network: Network, options: SolverOptions | None = None) -> None:
        self.network = network
        self.options = options or SolverOptions()
        self.asm: Assembly = assemble(network)
        asm = self.asm
        self._n = asm.n
        self._m = asm.m
        self._quad = self.options.input_hold == "quadratic"
        self._elems = [_Elem(asm, j) for j in range(len(network.frictions))]
        self._src = [(j, network.index(s.node), s.gain, s.model, isinstance(s.model, SpeedTable))
                     for j, s in enumerate(network.sources)]
        # the speeds the inputs can depend on (speed-table nodes, element nodes), in a fixed
        # order: the predictor of a step evaluates only these rows of the propagated state
        rows = sorted({node for _, node, _, _, speed in self._src if speed}
                      | {el.ia for el in self._elems}
                      | {el.ib for el in self._elems if el.ib >= 0})
        pos = {node: i for i, node in enumerate(rows)}
        for el in self._elems:
            el.pa = pos[el.ia]
            el.pb = pos[el.ib] if el.ib >= 0 else -1
            el.qa = el.pa + len(rows)
            el.qb = el.pb + len(rows) if el.ib >= 0 else -1
        self._rows_x = np.array([asm.n + r for r in rows], dtype=np.intp)
        self._nrows = len(rows)
        self._src_w = [(j, pos.get(node, -1), gain, model, speed)
                       for j, node, gain, model, speed in self._src]
        n2, m = 2 * asm.n, asm.m
        # step buffer z = [X0; u0; u_mid; u1] (the u_mid part stays 0 for the linear hold)
        self._z = np.zeros(n2 + 3 * m)
        self._z_xu = self._z[:n2 + m]
        self._fused_key = ("engine-step", self._quad, self.options.tint_method, tuple(rows))
        self._zero_x = np.zeros(n2)
        self._input_of: dict[str, tuple[str, int]] = {}
        for j, e in enumerate(network.frictions):
            self._input_of[e.input_name] = ("element", j)
        for j, s in enumerate(network.sources):
            self._input_of[s.name] = ("source", j)
        self._ovr_elem: list[float | None] = [None] * len(self._elems)
        self._ovr_src: list[float | None] = [None] * len(self._src)
        self._dt = self.options.dt
        self._record = self.options.record
        self._paper = self.options.tint_method == "paper"
        self._arm_slip = self.options.arm_slip
        self._xl: tuple[np.ndarray | None, list[float]] = (None, [])
        self._build_input_plan()
        # paper estimate rows: p = S u - K q - C omega  ->  row vectors per element side
        self._pk = np.hstack([-asm.K, -asm.C])
        sh = network.shafts
        self._shaft_idx = (np.array([network.index(x.a) for x in sh], dtype=int),
                           np.array([-1 if x.b is None else network.index(x.b) for x in sh],
                                    dtype=int),
                           np.array([x.k for x in sh]), np.array([x.c for x in sh]))
        # shaft twists and twist rates [qa - qb; wa - wb] = Dsh @ X: +-1 entries, so each row
        # is the one rounded difference (all other terms are exact zeros)
        nsh, n = len(sh), asm.n
        Dsh = np.zeros((2 * nsh, 2 * n))
        for i, x in enumerate(sh):
            a = network.index(x.a)
            Dsh[i, a] = Dsh[nsh + i, n + a] = 1.0
            if x.b is not None:
                b = network.index(x.b)
                Dsh[i, b] = Dsh[nsh + i, n + b] = -1.0
        self._Dsh = Dsh
        self._shaft_names = tuple(x.name for x in sh)
        self.reset()

    # ------------------------------------------------------------------ public API -----------
    def reset(self) -> None:
        """Back to the network's initial state (overrides are kept)."""
        asm = self.asm
        self.t = 0.0
        self._X = initial_state(asm)
        ne = len(self._elems)
        self._mode = [SLIPPING] * ne
        self._dir = [1.0] * ne
        self._armed = [True] * ne
        self._events: list[TransitionEvent] = []
        self._lock_loss = 0.0
        self._nstep = 0
        self._last_event_t = math.nan
        self._same_t_events = 0
        self._gmem: dict[int, float] = {}
        self._nan_el = [math.nan] * ne
        self._mode_t = tuple(self._mode)
        self._cfg = asm.configuration(frozenset())
        stuck0 = set(self.network.initial.stuck)
        w = self._X[self._n:]
        for j, el in enumerate(self._elems):
            F = self._force(j, 0.0)
            s = w[el.ia] - (w[el.ib] if el.ib >= 0 else 0.0)
            if F <= 0.0:
                self._mode[j] = OPEN
            elif el.name in stuck0:
                self._mode[j] = STUCK
            else:
                self._dir[j] = 1.0 if s >= 0 else -1.0
        self._set_config(frozenset(self._elems[j].name for j in range(ne)
                                   if self._mode[j] == STUCK), project=True)
        zero = [j for j, el in enumerate(self._elems) if self._mode[j] == SLIPPING and
                abs(w[el.ia] - (w[el.ib] if el.ib >= 0 else 0.0)) <= 1e-12]
        self._refresh()
        if zero:
            self._resolve(lock=zero, brk=[], opened=[], closed=[], record=False)
        self._refresh()
        self._alpha_prev: np.ndarray | None = self._acc().copy()
        self._E0 = self._energy(self._X)
        self._limit = self.options.energy_limit or (1e6 * self._E0 + 1e9)
        self._rec: list[tuple] = []
        self._rec_start = self._sample()

    def set_override(self, input_name: str, value: float | None) -> None:
        """Replace the named input (element normal force / pressure, or torque source value
        before its gain) by a constant from the next step on; ``None`` restores the profile."""
        if input_name not in self._input_of:
            raise UnknownElementError(
                f"unknown input {input_name!r} (known: {sorted(self._input_of)})")
        kind, j = self._input_of[input_name]
        if value is not None:
            try:
                v = float(value)
            except (TypeError, ValueError) as exc:
                raise InputValidationError(f"override {input_name!r}: not a number") from exc
            if not math.isfinite(v):
                raise InputValidationError(f"override {input_name!r}: value must be finite")
            if kind == "element" and v < 0.0:
                raise InputValidationError(
                    f"override {input_name!r}: normal force / pressure must be >= 0")
            value = v
        if kind == "element":
            if self._ovr_elem[j] == value:
                return
            self._ovr_elem[j] = value
        else:
            if self._ovr_src[j] == value:
                return
            self._ovr_src[j] = value
        self._build_input_plan()
        # the next step starts from the new input (not a ramp from the old one)
        self._refresh()
        if self.options.record:
            self._rec.append(self._sample())

    def overrides(self) -> dict[str, float]:
        out = {}
        for name, (kind, j) in self._input_of.items():
            v = self._ovr_elem[j] if kind == "element" else self._ovr_src[j]
            if v is not None:
                out[name] = v
        return out

    @property
    def events(self) -> tuple[TransitionEvent, ...]:
        return tuple(self._events)

    @property
    def state(self) -> SimState:
        n = self._n
        X = self._X
        xl = self._x_list(X)
        Xc = X.copy()
        q, w = Xc[:n], Xc[n:]
        asm = self.asm
        nsh = len(self._shaft_names)
        d = self._Dsh.dot(X)
        _, _, k, c = self._shaft_idx
        st = k * d[:nsh] + c * d[nsh:]
        elems = []
        Fs, tsts, modes, tints = self._F, self._tst, self._mode, self._tint_el
        for j, el in enumerate(self._elems):
            xb = el.xb
            s = xl[el.xa] - (xl[xb] if xb >= 0 else 0.0)
            mode = modes[j]
            tint = tints[j]
            if mode == STUCK:
                torque = tint
            elif mode == SLIPPING:
                torque = float(self._u[el.col])
            else:
                torque = 0.0
            elems.append(_frozen(ElementSnapshot, {
                "name": el.name, "state": _CLUTCH_STATE[mode], "slip": s,
                "torque": float(torque), "tst": float(tsts[j]), "tint": float(tint),
                "normal_force": float(Fs[j]), "mu": float(el.friction(abs(s)))}))
        return _frozen(SimState, {  # type: ignore[return-value]
            "t": self.t, "coordinate_names": asm.names, "q": q, "omega": w,
            "alpha": self._acc().copy(), "shaft_names": self._shaft_names, "shaft_torque": st,
            "source_torque": self._u[:asm.n_sources].copy(), "elements": tuple(elems),
            "stuck": self._cfg.stuck})

    def advance(self, duration: float, progress: Callable[[float], None] | None = None,
                before_step: Callable[[], None] | None = None) -> list[TransitionEvent]:
        """Advance the model by ``duration`` seconds; return the transitions located inside.

        ``progress(t)`` is called every 256 steps and at the end; ``before_step()`` before every
        physics step (the real-time runtime applies the commands received meanwhile there)."""
        if not (math.isfinite(duration) and duration >= 0):
            raise InputValidationError("advance: duration must be finite and >= 0")
        n_before = len(self._events)
        t_target = self.t + duration
        dt = self._dt
        # A target that is a grid point up to rounding lands exactly on it. Without this, many
        # short calls (the real-time node advances by one step at a time) accumulate rounding in
        # t, fall off the grid by more than eps after ~1e5 calls and then take a sliver step plus
        # an off-size step per call, each needing a fresh matrix exponential (10x slower).
        grid = round(t_target / dt) * dt
        if abs(t_target - grid) <= 1e-9 * dt:
            t_target = grid
        eps = 1e-12 * max(1.0, abs(t_target))
        t_stop = t_target - eps
        step = self._step
        k = 0
        # steps end on the grid t = i * dt (anchored at t = 0): after an event inside a step the
        # remainder to the next grid point is a partial step, so samples stay aligned
        while (t := self.t) < t_stop:
            t_next = (math.floor((t + eps) / dt) + 1) * dt
            if t_next > t_stop:
                t_next = t_target
            h = t_next - t
            if abs(h - dt) <= eps:
                h = dt
            if before_step is not None:
                before_step()
            step(h, t_next)
            k += 1
            if progress is not None and (k & 255) == 0:
                progress(self.t)
        if k:
            self._check_divergence()
        if progress is not None:
            progress(self.t)
        return self._events[n_before:]

    def _check_divergence(self) -> None:
        X = self._X
        why = divergence(self._energy(X), self._limit, X[self._n:], self.options.speed_limit)
        if why is not None:
            raise SolverDivergence(f"diverged at t={self.t:.9g} s: {why}")

    # ------------------------------------------------------------------ internals ------------
    def _force(self, j: int, t: float) -> float:
        el = self._elems[j]
        ov = self._ovr_elem[j]
        v = el.profile(t) if ov is None else ov
        return v * el.area if el.area is not None else v

    def _set_config(self, stuck: frozenset[str], project: bool) -> None:
        cfg = self.asm.configuration(stuck)
        self._cfg = cfg
        # do the inputs depend on the state in this configuration (slip-dependent friction of a
        # sliding element, speed-dependent torque source)?
        dep = any(speed for _, _, _, _, speed in self._src)
        for j, el in enumerate(self._elems):
            if self._mode[j] == SLIPPING and not (
                    isinstance(el.friction, ConstantMu)
                    or (isinstance(el.friction, LinearMu) and el.friction.slope == 0.0)):
                dep = True
        self._state_free = not dep
        self._prop: Propagator = propagator(self.asm, cfg, self.options.dt)
        if project:
            n = self._n
            w = self._X[n:]
            w_new = cfg.proj @ w
            ke0 = 0.5 * float(w @ (self.asm.J * w))
            ke1 = 0.5 * float(w_new @ (self.asm.J * w_new))
            self._lock_loss += ke0 - ke1
            X = self._X.copy()
            X[n:] = w_new
            self._X = X

    def _inputs(self, t: float, X: np.ndarray) -> tuple[np.ndarray, list[float], list[float]]:
        """u(t, X), the normal forces and the holding torques for the current modes."""
        w = None if self._state_free else X[self._rows_x].tolist()
        u, Fs, tst = self._inputs_w(t, w)
        return np.array(u), Fs, tst

    def _build_input_plan(self) -> None:
        """Hot-path plan of the inputs for the current overrides: the values of overridden and
        constant sources and normal forces are taken once here (the same arithmetic as per
        call); speed-table and time-profile sources are listed for evaluation."""
        u_base = [0.0] * self._m
        speed: list[tuple[int, int, float, Callable[[float], float]]] = []
        timed: list[tuple[int, float, Callable[[float], float]]] = []
        for j, pos, gain, model, is_speed in self._src_w:
            ov = self._ovr_src[j]
            if ov is not None:
                u_base[j] = gain * ov
            elif is_speed:
                speed.append((j, pos, gain, model))
            elif type(model) is Constant:
                u_base[j] = gain * model(0.0)
            else:
                timed.append((j, gain, model))
        f_const: list[float | None] = []
        for j, el in enumerate(self._elems):
            ov = self._ovr_elem[j]
            if ov is None and type(el.profile) is not Constant:
                f_const.append(None)
                continue
            F = el.profile(0.0) if ov is None else ov
            if el.area is not None:
                F *= el.area
            f_const.append(F)
        self._u_base, self._src_speed, self._src_time = u_base, speed, timed
        # the speed tables' data for the inlined interpolation of _inputs_pair (exactly
        # SpeedTable.__call__)
        r = self._nrows
        self._src_tab = [(j, pos, pos + r, gain, model.speed, model.torque,  # type: ignore[attr-defined]
                          model._dy, model._dx, model._lo, model._hi)  # type: ignore[attr-defined]
                         for j, pos, gain, model in speed]
        self._f_const = f_const

    def _inputs_w(self, t: float, w: Sequence[float] | None
                  ) -> tuple[list[float], list[float], list[float]]:
        """u(t, X) (as a list), forces and holding torques from the input-relevant speeds ``w``
        (the rows ``_rows_x`` of X; None when the inputs do not depend on the state)."""
        u = self._u_base[:]
        for j, pos, gain, model in self._src_speed:
            u[j] = gain * model(w[pos])  # type: ignore[index]
        for j, gain, model in self._src_time:
            u[j] = gain * model(t)
        Fs = []
        tst = []
        mode, dirs, fc = self._mode, self._dir, self._f_const
        for j, el in enumerate(self._elems):
            F = fc[j]
            if F is None:
                F = el.profile(t)
                if el.area is not None:
                    F *= el.area
            Fs.append(F)
            m = mode[j]
            if m == SLIPPING:
                d = dirs[j]
                if w is None:
                    sd = 0.0
                else:
                    pb = el.pb
                    sd = d * (w[el.pa] - (w[pb] if pb >= 0 else 0.0))
                u[el.col] = d * el.capacity(el.friction(sd if sd > 0.0 else 0.0), F, d)
                tst.append(el.capacity(el.mu_s, F, d))
            elif m == STUCK:
                tst.append(-1.0)  # filled by _holding once Tint is known
            else:
                tst.append(0.0)
        return u, Fs, tst  # type: ignore[return-value]

    def _inputs_pair(self, t1: float, tm: float, wv: Sequence[float] | None
                     ) -> tuple[list[float], list[float], list[float], list[float]]:
        """``_inputs_w(t1, w1)`` and the inputs alone at ``tm`` (the step-end and midpoint
        inputs of the quadratic hold) in one pass, with ``wv = [w1; wm]`` at the input-relevant
        rows (None when the inputs do not depend on the state); the same values."""
        u1 = self._u_base[:]
        um = u1[:]
        bis = bisect.bisect_right
        for j, pos, posm, gain, xs, ys, dy, dx, lo, hi in self._src_tab:
            # SpeedTable.__call__ inlined, at the end and the midpoint speed
            x = wv[pos]  # type: ignore[index]
            if x <= lo:
                v = ys[0]
            elif x >= hi:
                v = ys[-1]
            else:
                i = bis(xs, x)
                v = ys[i - 1] + dy[i] * (x - xs[i - 1]) / dx[i]
            u1[j] = gain * v
            x = wv[posm]  # type: ignore[index]
            if x <= lo:
                v = ys[0]
            elif x >= hi:
                v = ys[-1]
            else:
                i = bis(xs, x)
                v = ys[i - 1] + dy[i] * (x - xs[i - 1]) / dx[i]
            um[j] = gain * v
        for j, gain, model in self._src_time:
            u1[j] = gain * model(t1)
            um[j] = gain * model(tm)
        Fs = []
        tst = []
        mode, dirs, fc = self._mode, self._dir, self._f_const
        for j, el in enumerate(self._elems):
            F = fc[j]
            pw = el.pwl
            if F is None:
                if pw is None:
                    F = el.profile(t1)
                else:  # PiecewiseLinear.__call__ inlined
                    ts, vs, dv, dts, lo, hi = pw
                    if t1 <= lo:
                        F = vs[0]
                    elif t1 >= hi:
                        F = vs[-1]
                    else:
                        i = bis(ts, t1)
                        dd = dts[i]
                        F = vs[i] if dd == 0.0 else vs[i - 1] + dv[i] * (t1 - ts[i - 1]) / dd
                if el.area is not None:
                    F *= el.area
            Fs.append(F)
            m = mode[j]
            if m == SLIPPING:
                d = dirs[j]
                Fm = fc[j]
                if Fm is None:
                    if pw is None:
                        Fm = el.profile(tm)
                    else:
                        ts, vs, dv, dts, lo, hi = pw
                        if tm <= lo:
                            Fm = vs[0]
                        elif tm >= hi:
                            Fm = vs[-1]
                        else:
                            i = bis(ts, tm)
                            dd = dts[i]
                            Fm = vs[i] if dd == 0.0 else vs[i - 1] + dv[i] * (tm - ts[i - 1]) / dd
                    if el.area is not None:
                        Fm *= el.area
                if wv is None:
                    s1 = sm = 0.0
                else:
                    pb, qb = el.pb, el.qb
                    s1 = d * (wv[el.pa] - (wv[pb] if pb >= 0 else 0.0))
                    sm = d * (wv[el.qa] - (wv[qb] if qb >= 0 else 0.0))
                s1 = s1 if s1 > 0.0 else 0.0
                sm = sm if sm > 0.0 else 0.0
                tb = el.mu_tab
                if tb is None:
                    mu1, mum = el.friction(s1), el.friction(sm)
                else:  # TabulatedMu.__call__ inlined
                    xs, ys, dy, dx, lo, hi = tb
                    if s1 <= lo:
                        mu1 = ys[0]
                    elif s1 >= hi:
                        mu1 = ys[-1]
                    else:
                        i = bis(xs, s1)
                        mu1 = ys[i - 1] + dy[i] * (s1 - xs[i - 1]) / dx[i]
                    if sm <= lo:
                        mum = ys[0]
                    elif sm >= hi:
                        mum = ys[-1]
                    else:
                        i = bis(xs, sm)
                        mum = ys[i - 1] + dy[i] * (sm - xs[i - 1]) / dx[i]
                cf = el.cf
                if cf is None:
                    cap = el.capacity
                    u1[el.col] = d * cap(mu1, F, d)
                    um[el.col] = d * cap(mum, Fm, d)
                    tst.append(cap(el.mu_s, F, d))
                else:  # ClutchGeometry.capacity inlined
                    u1[el.col] = d * (0.0 if F <= 0.0 else cf * mu1 * F)
                    um[el.col] = d * (0.0 if Fm <= 0.0 else cf * mum * Fm)
                    tst.append(0.0 if F <= 0.0 else cf * el.mu_s * F)
            elif m == STUCK:
                tst.append(-1.0)  # filled by _holding once Tint is known
            else:
                tst.append(0.0)
        return u1, Fs, tst, um  # type: ignore[return-value]

    def _holding(self, tint: np.ndarray, Fs: list[float], tst: list[float],
                 tint_list: list[float] | None = None) -> None:
        elems = self._elems
        tl = tint.tolist() if tint_list is None else tint_list
        for j, tk in zip(self._cfg.stuck_order, tl, strict=True):
            el = elems[j]
            F = Fs[j]
            hc = el.hold
            if hc is None:
                tst[j] = el.capacity(el.mu_s, F, 1.0 if tk >= 0 else -1.0)
            elif F <= 0.0:
                tst[j] = 0.0
            else:  # ClutchGeometry / BandGeometry.capacity(mu_s, F, d) inlined
                e, a, ep, em = hc
                if e == 0.0:
                    tst[j] = a * F
                else:
                    tst[j] = a * F * (ep if (1.0 if tk >= 0 else -1.0) * e > 0.0 else em)

    def _tint(self, X: np.ndarray, u: np.ndarray, alpha_prev: np.ndarray) -> np.ndarray:
        cfg = self._cfg
        if not cfg.stuck_order:
            return np.zeros(0)
        if self.options.tint_method == "exact":
            return cfg.tint_x.dot(X) + cfg.tint_u.dot(u)
        p = self._pk @ X + self.asm.S @ u
        J = self.asm.J
        out = np.empty(len(cfg.stuck_order))
        for k, j in enumerate(cfg.stuck_order):
            el = self._elems[j]
            left = p[el.ia] - J[el.ia] * alpha_prev[el.ia]
            if el.ib >= 0:
                right = J[el.ib] * alpha_prev[el.ib] - p[el.ib]
                out[k] = 0.5 * (left + right)
            else:
                out[k] = left
        return out

    def _refresh(self) -> None:
        """Recompute u, forces, accelerations, Tint, Tst at the current (t, X)."""
        u, Fs, tst = self._inputs(self.t, self._X)
        self._u, self._F = u, Fs
        cfg = self._cfg
        self._alpha: np.ndarray | None = cfg.acc_x.dot(self._X) + cfg.acc_u.dot(u)
        ap = getattr(self, "_alpha_prev", None)
        if ap is None:
            ap = self._alpha
        tint = self._tint(self._X, u, ap)
        self._holding(tint, Fs, tst)
        self._tst = tst
        self._tint_vec = tint
        te = [math.nan] * len(self._elems)
        for k, j in enumerate(cfg.stuck_order):
            te[j] = float(tint[k])
        self._tint_el = te

    def _energy(self, X: np.ndarray) -> float:
        n = self._n
        q, w = X[:n], X[n:]
        with np.errstate(all="ignore"):
            return 0.5 * float(w @ (self.asm.J * w)) + 0.5 * float(q @ (self.asm.K @ q))

    def _x_list(self, X: np.ndarray) -> list[float]:
        """``X.tolist()``, reused when X is the last step's end state."""
        Xc, xl = self._xl
        if Xc is X:
            return xl
        xl = X.tolist()
        self._xl = (X, xl)
        return xl

    def _sample(self) -> tuple:
        self._mode_t = tuple(self._mode)
        return (self.t, self._X, self._u, self._mode_t, self._F, self._tst, self._tint_el,
                self._u)

    def _acc(self) -> np.ndarray:
        """Exact accelerations at the current (t, X, u) (computed on demand, cached)."""
        a = self._alpha
        if a is None:
            cfg = self._cfg
            a = cfg.acc_x.dot(self._X) + cfg.acc_u.dot(self._u)
            self._alpha = a
        return a

    def _fused(self, prop: Propagator) -> tuple[np.ndarray, np.ndarray]:
        """Step matrices of a propagator of the current configuration (built once, kept with
        it), acting on z = [X0; u0; u_mid; u1]:

        * ``Fz``: [X1; alpha1; Tint1] = Fz @ z -- the predictor ``P X0 + Q1 u0`` and the
          corrector of the hold (``Rc [u0; um; u1]``, or ``Q2 (u1 - u0)``) in one product, with
          the exact accelerations ``acc_x X1 + acc_u u1`` and (exact Tint) constraint torques
          ``tint_x X1 + tint_u u1`` at the step end;
        * ``Fp``: [predicted speeds; mid-step speeds] = Fp @ [X0; u0] at the input-relevant
          rows (the predictor state ``Xp`` and the midpoint ``(X0 + Xp) / 2`` of the hold).

        The same linear maps as the step written out, evaluated in one mat-vec each (they
        differ from it by floating-point reassociation only)."""
        f = prop.aux.get(self._fused_key)
        if f is None:
            m, n2 = self._m, 2 * self._n
            cfg = self._cfg
            if self._quad:
                R = prop.Rc
                Fx = np.hstack([prop.P, prop.Q1 + R[:, :m], R[:, m:]])
            else:
                Fx = np.hstack([prop.P, prop.Q1 - prop.Q2, np.zeros_like(prop.Q2), prop.Q2])
            blocks = [Fx, cfg.acc_x @ Fx]
            blocks[1][:, n2 + 2 * m:] += cfg.acc_u
            if cfg.stuck_order and not self._paper:
                Ft = cfg.tint_x @ Fx
                Ft[:, n2 + 2 * m:] += cfg.tint_u
                blocks.append(Ft)
            rows = self._rows_x
            nr = len(rows)
            Fp = np.zeros((2 * nr, n2 + m))
            Fp[:nr] = np.hstack([prop.P, prop.Q1])[rows]
            Fp[nr:] = 0.5 * Fp[:nr]
            Fp[nr + np.arange(nr), rows] += 0.5
            f = (np.ascontiguousarray(np.vstack(blocks)), Fp)
            prop.aux[self._fused_key] = f
        return f  # type: ignore[return-value]

    def _trial(self, X0: np.ndarray, u0: np.ndarray, t0: float, h: float, prop: Propagator
               ) -> tuple[np.ndarray, np.ndarray, list[float], list[float], np.ndarray | None,
                          np.ndarray, np.ndarray]:
        """One step: predictor with u frozen, inputs at the end (and midpoint), corrector with
        the linear (or quadratic) hold; returns X1, u1, forces, holding torques, u_mid (None
        when not recording), and the step-end accelerations and (exact method, stuck elements)
        constraint torques."""
        f: tuple[np.ndarray, np.ndarray] = (prop.aux.get(self._fused_key)  # type: ignore[assignment]
                                            or self._fused(prop))
        Fz, Fp = f
        z = self._z
        n2, m = 2 * self._n, self._m
        z[:n2] = X0
        z[n2:n2 + m] = u0
        wv: list[float] | None = None
        if not self._state_free:
            wv = Fp.dot(self._z_xu).tolist()
        if self._quad:
            u1l, Fs, tst, uml = self._inputs_pair(t0 + h, t0 + 0.5 * h, wv)
            z[n2 + m:] = uml + u1l
            # u_mid is kept for the recorded samples only (the energy bookkeeping)
            um = z[n2 + m:n2 + 2 * m].copy() if self._record else None
        else:
            r = self._nrows
            wp = None if wv is None else wv[:r]
            u1l, Fs, tst = self._inputs_w(t0 + h, wp)
            z[n2 + 2 * m:] = u1l  # the u_mid columns of Fz are zero for the linear hold
            um = 0.5 * (u0 + z[n2 + 2 * m:]) if self._record else None
        y = Fz.dot(z)
        n3 = n2 + self._n
        self._y = y
        # X1, alpha1, Tint1 are views of the fresh product y (nothing writes to it)
        return (y[:n2], z[n2 + 2 * m:].copy(), Fs, tst, um, y[n2:n3], y[n3:])

    def _step(self, h: float, t_end: float | None = None) -> None:
        n = self._n
        t0, X0, u0, a0 = self.t, self._X, self._u, self._alpha
        cfg = self._cfg
        prop = self._prop if h == self._dt else propagator(self.asm, cfg, h)
        X1, u1, Fs1, tst1, um, a1, tint1 = self._trial(X0, u0, t0, h, prop)
        paper = self._paper
        stuck_order = cfg.stuck_order
        if paper and a0 is None:
            a0 = self._acc()
        # [X1; alpha1; Tint1] as floats (X1 first: indexable like X1.tolist())
        w1 = self._y.tolist()
        self._xl = (X1, w1)
        if stuck_order:
            if paper:
                tint1 = self._tint(X1, u1, a0)  # type: ignore[arg-type]
                tl1 = tint1.tolist()
            else:
                tl1 = w1[3 * n:]
            self._holding(tint1, Fs1, tst1, tl1)
        else:
            tint1 = self._tint_vec
            tl1 = []
        # ---- event detection (cheap, at the step ends + Hermite interior check) ----
        cands: list[tuple[str, int]] = []
        mode = self._mode
        w0 = None
        armed = self._armed
        for j, el in enumerate(self._elems):
            m = mode[j]
            if m == OPEN:
                if Fs1[j] > 0.0:
                    cands.append(("close", j))
                continue
            if Fs1[j] <= 0.0:
                cands.append(("open", j))
                continue
            if m == SLIPPING:
                ib = el.ib
                xb = el.xb
                d = self._dir[j]
                s1 = d * (w1[el.xa] - (w1[xb] if xb >= 0 else 0.0))
                if not armed[j]:
                    # just broken away / reversed: the slip starts at ~0 (within the event
                    # tolerance, possibly a hair on the old side); re-lock only if it moves the
                    # wrong way beyond arm_slip
                    if s1 > self._arm_slip:
                        armed[j] = True
                    elif s1 < -self._arm_slip:
                        if w0 is None:
                            w0 = self._x_list(X0)
                        s0 = d * (w0[el.xa] - (w0[xb] if xb >= 0 else 0.0))
                        if s1 < s0:
                            cands.append(("lock", j))
                    continue
                if s1 <= 0.0:
                    cands.append(("lock", j))
                    continue
                if w0 is None:
                    w0 = self._x_list(X0)
                s0 = d * (w0[el.xa] - (w0[xb] if xb >= 0 else 0.0))
                if s1 >= s0 and s0 > 4.0 * abs(s1 - s0):
                    continue  # rising slip far from zero: no dip possible within the step
                if a0 is None:
                    a0 = self._acc()
                ds0 = d * float(a0[el.ia] - (a0[ib] if ib >= 0 else 0.0))
                if ds0 >= 0.0 or s1 > s0 - ds0 * h:
                    continue  # no dip possible: slip rising at start, or end above the tangent
                ds1 = d * float(a1[el.ia] - (a1[ib] if ib >= 0 else 0.0))
                if ds1 > 0.0 and _hermite_min(s0, ds0 * h, s1, ds1 * h) < 0.0:
                    cands.append(("lock", j))
        if stuck_order:
            tint0 = self._tint_vec
            gm = self._gmem
            for k, j in enumerate(stuck_order):
                if mode[j] != STUCK or Fs1[j] <= 0.0:
                    continue
                g1 = abs(tl1[k]) - tst1[j]
                g0 = abs(float(tint0[k])) - self._tst[j] if k < len(tint0) else g1
                gm1 = gm.get(j, g0)
                gm[j] = g0
                if g1 > 0.0:
                    cands.append(("break", j))
                    continue
                if paper or max(g0, g1) + abs(g1 - g0) + abs(g1 - 2.0 * g0 + gm1) < 0.0:
                    continue
                # derivative estimates for the Hermite interior check
                sg = 1.0 if tl1[k] >= 0 else -1.0
                du = (u1 - u0) / h
                tx, tu = cfg.tint_x[k], cfg.tint_u[k]
                if a0 is None:
                    a0 = self._acc()
                dT1 = float(tx[:n] @ X1[n:] + tx[n:] @ a1 + tu @ du)
                dT0 = float(tx[:n] @ X0[n:] + tx[n:] @ a0 + tu @ du)
                dst = (tst1[j] - self._tst[j]) / h
                dg0 = sg * dT0 - dst
                dg1 = sg * dT1 - dst
                if dg0 > 0.0 and dg1 < 0.0 and -_hermite_min(-g0, -dg0 * h, -g1, -dg1 * h) > 0:
                    cands.append(("break", j))
        t1 = t0 + h if t_end is None else t_end
        if not cands:
            self._accept(t1, X1, u1, Fs1, tst1, a1, tint1, a0, um, tl1)
            return
        if paper and all(c[0] == "break" for c in cands):
            # the paper checks Tint once per step: break away at the step end, no location
            self._accept(t1, X1, u1, Fs1, tst1, a1, tint1, a0, um)
            self._transition([j for _, j in cands if _ == "break"], "break")
            return
        self._locate_and_transition(h, cands, prop, X1)

    def _accept(self, t: float, X: np.ndarray, u: np.ndarray, Fs: list[float], tst: list[float],
                a: np.ndarray | None, tint: np.ndarray, a_prev: np.ndarray | None,
                um: np.ndarray | None, tint_list: list[float] | None = None) -> None:
        # 0 * x is 0 for every finite x and NaN for inf / NaN: one cheap finiteness test
        if not math.isfinite(X.dot(self._zero_x)):
            raise SolverDivergence(f"diverged at t={t:.9g} s: non-finite state")
        self.t = float(t)
        self._X, self._u, self._F, self._tst = X, u, Fs, tst
        self._alpha_prev = a_prev
        self._alpha = a
        self._tint_vec = tint
        stuck_order = self._cfg.stuck_order
        if stuck_order:
            te = self._nan_el[:]
            tl = tint.tolist() if tint_list is None else tint_list
            for j, tk in zip(stuck_order, tl, strict=True):
                te[j] = tk
            self._tint_el = te
        else:
            self._tint_el = self._nan_el
        if self._record:
            self._rec.append((t, X, u, self._mode_t, Fs, tst, self._tint_el, um))
        self._nstep += 1
        if self._nstep & 127 == 0:
            self._check_divergence()

    # ---------------------------------------------------------------- event location --------
    def _event_gd(self, kind: str, j: int, X: np.ndarray, u: np.ndarray, Fs: list[float],
                  tst: list[float], a_prev: np.ndarray, du: np.ndarray, dtst: float
                  ) -> tuple[float, float]:
        """Event function (negative before, >= 0 at / after the event) and its time derivative
        at a state of the current configuration (exact for a lock; inputs taken linear over the
        step, as the integrator does, for a break-away)."""
        el = self._elems[j]
        n = self._n
        cfg = self._cfg
        alpha = cfg.acc_x.dot(X) + cfg.acc_u.dot(u)
        d = self._dir[j]
        if kind == "lock":
            s = d * (X[n + el.ia] - (X[n + el.ib] if el.ib >= 0 else 0.0))
            ds = d * (alpha[el.ia] - (alpha[el.ib] if el.ib >= 0 else 0.0))
            return -float(s), -float(ds)
        k = cfg.stuck_order.index(j)
        tint = self._tint(X, u, a_prev)
        self._holding(tint, Fs, tst)
        tk = float(tint[k])
        tx = cfg.tint_x[k]
        dT = float(tx[:n] @ X[n:] + tx[n:] @ alpha + cfg.tint_u[k] @ du)
        sg = 1.0 if tk >= 0 else -1.0
        return abs(tk) - tst[j], sg * dT - dtst

    def _locate_and_transition(self, h: float, cands: list[tuple[str, int]], prop_full: Propagator,
                               X1_full: np.ndarray) -> None:
        t0, X0, u0, a0 = self.t, self._X, self._u, self._acc()
        asm, cfg = self.asm, self._cfg
        tol = self.options.event_tol
        memo: dict[float, tuple] = {}

        def trial(tau: float) -> tuple:
            r = memo.get(tau)
            if r is None:
                p = prop_full if tau == h else propagator(asm, cfg, tau, cache=False)
                r = self._trial(X0, u0, t0, tau, p)[:5]
                memo[tau] = r
            return r

        X1, u1, Fs1, tst1, um1 = trial(h)
        if cfg.stuck_order:
            self._holding(self._tint(X1, u1, a0), Fs1, tst1)
        du = (u1 - u0) / h

        roots: list[tuple[float, str, int]] = []
        for kind, j in cands:
            if kind in ("open", "close"):
                f = functools.partial(self._fn_open_close, kind, j, t0)
                glo = f(0.0)
                if glo >= 0.0:
                    roots.append((0.0, kind, j))
                    continue
                ghi = f(h)
                if ghi < 0.0:
                    continue
                roots.append((_find_root(f, 0.0, h, glo, ghi, tol,
                                         self.options.max_event_iterations), kind, j))
                continue
            dtst = (tst1[j] - self._tst[j]) / h if kind == "break" else 0.0

            def fg(tau: float, kind: str = kind, j: int = j, dtst: float = dtst
                   ) -> tuple[float, float]:
                if tau == 0.0:
                    return self._event_gd(kind, j, X0, u0, list(self._F), list(self._tst), a0,
                                          du, dtst)
                X, u, Fs, tst, _ = trial(tau)
                return self._event_gd(kind, j, X, u, Fs, list(tst), a0, du, dtst)

            g0, dg0 = fg(0.0)
            lo = 0.0
            if g0 >= 0.0 and kind == "lock" and not self._armed[j]:
                # just broken away / reversed: the slip sits at ~0, possibly a hair on the old
                # side; a re-crossing later in the step is what was flagged
                lo = min(0.5 * h, max(1e3 * tol, 1e-4 * h))
                g_lo, _ = fg(lo)
                if g_lo < 0.0:
                    g0 = g_lo
                else:
                    lo = 0.0
            if g0 >= 0.0:
                roots.append((0.0, kind, j))
                continue
            g1, dg1 = fg(h)
            g1_full = g1
            hi = h
            if g1 < 0.0:
                # interior crossing flagged by the Hermite check: test the cubic's maximum
                s_m = _hermite_argmax(g0, dg0 * h, g1, dg1 * h)
                if s_m is None:
                    continue
                gm, _ = fg(s_m * h)
                if gm < 0.0:
                    continue
                hi, g1 = s_m * h, gm
            guess = _hermite_first_root(g0, dg0 * h, g1_full, dg1 * h, hi / h) * h
            tau = _newton_bracket(fg, lo, hi, g0, g1, guess, tol,
                                  self.options.max_event_iterations, exact=(kind == "lock"))
            roots.append((tau, kind, j))
        if not roots:
            # false alarm of the interior checks: accept the full step
            tint1 = self._tint(X1, u1, a0)
            self._holding(tint1, Fs1, tst1)
            self._accept(t0 + h, X1, u1, Fs1, tst1, None, tint1, a0, um1)
            return
        tau_star = min(r[0] for r in roots)
        group = [(k, j) for tau, k, j in roots if tau <= tau_star + tol]
        if tau_star > 0.0:
            X, u, Fs, tst, um = trial(tau_star)
            tint = self._tint(X, u, a0)
            self._holding(tint, Fs, tst)
            self._accept(t0 + tau_star, X, u, Fs, tst, None, tint, a0, um)
        by_kind: dict[str, list[int]] = {"lock": [], "break": [], "open": [], "close": []}
        for k, j in group:
            by_kind[k].append(j)
        if self.t == self._last_event_t:
            self._same_t_events += 1
            if self._same_t_events > 100:
                raise SolverDivergence(
                    f"more than 100 transitions at t={self.t:.9g} s (Zeno chatter)")
        else:
            self._last_event_t, self._same_t_events = self.t, 0
        self._resolve(lock=by_kind["lock"], brk=by_kind["break"], opened=by_kind["open"],
                      closed=by_kind["close"], record=True)

    def _fn_open_close(self, kind: str, j: int, t0: float, tau: float) -> float:
        """OPEN: event once F <= 0; CLOSE: event once F > 0 (strictly)."""
        F = self._force(j, t0 + tau)
        if kind == "open":
            return -F
        return F if F > 0.0 else F - 1e-30

    def _transition(self, js: list[int], kind: str) -> None:
        if kind == "break":
            self._resolve(lock=[], brk=js, opened=[], closed=[], record=True)

    def _resolve(self, lock: list[int], brk: list[int], opened: list[int], closed: list[int],
                 record: bool) -> None:
        """Apply the transitions found at the current time (one rule: :func:`next_state`)."""
        n = self._n
        t = self.t
        X = self._X
        w = X[n:]
        ev: list[TransitionEvent] = []
        mode, dirs = self._mode, self._dir
        self._state_free = False  # modes change below; recomputed by _set_config
        tint_now = dict(zip((self._elems[j].name for j in self._cfg.stuck_order),
                            (float(x) for x in self._tint_vec), strict=True))
        for j in opened:
            el = self._elems[j]
            ev.append(TransitionEvent(t, el.name, EventKind.OPEN, tint_now.get(el.name, math.nan),
                                      0.0))
            mode[j] = OPEN
        for j in closed:
            el = self._elems[j]
            s = w[el.ia] - (w[el.ib] if el.ib >= 0 else 0.0)
            ev.append(TransitionEvent(t, el.name, EventKind.CLOSE, math.nan, 0.0))
            mode[j] = SLIPPING
            dirs[j] = 1.0 if s >= 0 else -1.0
            self._armed[j] = True
            if abs(s) <= 1e-12 * max(1.0, float(np.max(np.abs(w)))):
                lock = [*lock, j]
        for j in brk:
            el = self._elems[j]
            tb = tint_now.get(el.name, 0.0)
            ev.append(TransitionEvent(t, el.name, EventKind.BREAK_AWAY, tb, self._tst[j]))
            mode[j] = SLIPPING
            dirs[j] = 1.0 if tb >= 0 else -1.0
            self._armed[j] = False
        trial = {j for j in range(len(self._elems)) if mode[j] == STUCK} | set(lock)
        prev_stuck = {j for j in range(len(self._elems)) if mode[j] == STUCK}
        alpha_prev = self._alpha_prev if self.options.tint_method == "paper" else self._acc()
        if alpha_prev is None:
            alpha_prev = self._acc()
        while True:
            for j in trial:
                mode[j] = STUCK
            stuck = frozenset(self._elems[j].name for j in trial)
            cfg = self.asm.configuration(stuck)
            w_p = cfg.proj @ w if cfg.dof else np.zeros(n)
            Xp = np.concatenate([X[:n], w_p])
            old_cfg = self._cfg
            self._cfg = cfg
            u, Fs, tst = self._inputs(t, Xp)
            tint = self._tint(Xp, u, alpha_prev)
            self._holding(tint, Fs, tst)
            self._cfg = old_cfg
            worst, ratio = -1, 1.0
            for k, j in enumerate(cfg.stuck_order):
                st = next_state(ClutchState.STUCK, 0.0, float(tint[k]), tst[j] * (1 + 1e-12),
                                Fs[j])
                if st is not ClutchState.STUCK:
                    r = abs(float(tint[k])) / max(tst[j], 1e-300)
                    if r > ratio or worst < 0:
                        worst, ratio = j, r
            if worst < 0:
                break
            k = cfg.stuck_order.index(worst)
            el = self._elems[worst]
            tk = float(tint[k])
            newdir = 1.0 if tk >= 0 else -1.0
            trial.discard(worst)
            mode[worst] = SLIPPING if Fs[worst] > 0.0 else OPEN
            if worst in prev_stuck:
                ev.append(TransitionEvent(t, el.name, EventKind.BREAK_AWAY, tk, tst[worst]))
                self._armed[worst] = False
            elif newdir != dirs[worst]:
                ev.append(TransitionEvent(t, el.name, EventKind.REVERSAL, tk, tst[worst]))
                self._armed[worst] = False
            else:
                self._armed[worst] = False
            dirs[worst] = newdir
        for k, j in enumerate(cfg.stuck_order):
            if j not in prev_stuck:
                ev.append(TransitionEvent(t, self._elems[j].name, EventKind.LOCK, float(tint[k]),
                                          tst[j]))
        self._set_config(stuck, project=True)
        self._mode_t = tuple(self._mode)
        self._gmem.clear()
        self._refresh()
        if record:
            self._events.extend(sorted(ev, key=lambda e: e.element))
            if self.options.record:
                self._rec.append(self._sample())

    # ---------------------------------------------------------------- results ---------------
    def result(self) -> SimulationResult:
        """The recorded run so far as a :class:`SimulationResult`."""
        return _build_result(self)


def _cubic(y0: float, m0: float, y1: float, m1: float) -> tuple[float, float, float, float]:
    """Coefficients (a, b, c, d) of the Hermite cubic a s^3 + b s^2 + c s + d on [0, 1]."""
    return (2 * y0 + m0 - 2 * y1 + m1, -3 * y0 - 2 * m0 + 3 * y1 - m1, m0, y0)


def _hermite_argmax(y0: float, m0: float, y1: float, m1: float) -> float | None:
    """Location in (0, 1) of the interior maximum of the Hermite cubic, if any."""
    a, b, c, _ = _cubic(y0, m0, y1, m1)
    best, arg = -math.inf, None
    if abs(a) < 1e-300:
        if b < 0:
            s = -c / (2 * b)
            if 0 < s < 1:
                return s
        return None
    disc = 4 * b * b - 12 * a * c
    if disc < 0:
        return None
    r = math.sqrt(disc)
    for s in ((-2 * b + r) / (6 * a), (-2 * b - r) / (6 * a)):
        if 0 < s < 1:
            v = ((a * s + (b)) * s + c) * s + y0
            if 6 * a * s + 2 * b < 0 and v > best:
                best, arg = v, s
    return arg


def _hermite_first_root(y0: float, m0: float, y1: float, m1: float, s_hi: float) -> float:
    """First sign change (from y0 < 0) of the Hermite cubic in (0, s_hi] by bisection; the
    linear interpolant if the cubic does not change sign there."""
    a, b, c, d = _cubic(y0, m0, y1, m1)

    def p(s: float) -> float:
        return ((a * s + b) * s + c) * s + d

    lo, hi = 0.0, s_hi
    if p(hi) < 0.0:
        return s_hi * (-y0) / (y1 - y0) if y1 != y0 else 0.5 * s_hi
    # the first crossing may precede another: scan coarsely, then bisect
    for i in range(1, 9):
        s = s_hi * i / 8
        if p(s) >= 0.0:
            hi = s
            break
        lo = s
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        if p(mid) >= 0.0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def _newton_bracket(fg: Callable[[float], tuple[float, float]], a: float, b: float, fa: float,
                    fb: float, x: float, tol: float, max_iter: int, exact: bool = True) -> float:
    """Safeguarded Newton on a bracket (fa < 0 <= fb); returns a point within tol of the root
    (an evaluated one when Newton has converged).  With ``exact=False`` the derivative is only
    an estimate: it is used for the first step, then secants through evaluated points."""
    if not (a < x < b):
        x = 0.5 * (a + b)
    prev: tuple[float, float] | None = None
    for _ in range(max_iter):
        gx, dgx = fg(x)
        if gx >= 0.0:
            b, fb = x, gx
        else:
            a, fa = x, gx
        if not exact and prev is not None and prev[0] != x and prev[1] != gx:
            dgx = (gx - prev[1]) / (x - prev[0])
        prev = (x, gx)
        if dgx != 0.0 and math.isfinite(dgx):
            xn = x - gx / dgx
        else:
            xn = a - fa * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if abs(xn - x) <= tol:
            return x
        if not (a < xn < b):
            xn = 0.5 * (a + b)
        if b - a <= tol:
            return b
        x = xn
    return b


def _hermite_min(y0: float, m0: float, y1: float, m1: float) -> float:
    """Minimum over [0, 1] of the cubic Hermite interpolant (values y, scaled slopes m)."""
    # p(s) = a s^3 + b s^2 + m0 s + y0
    a = 2 * y0 + m0 - 2 * y1 + m1
    b = -3 * y0 - 2 * m0 + 3 * y1 - m1
    best = min(y0, y1)
    # p'(s) = 3a s^2 + 2b s + m0
    if abs(a) < 1e-300:
        if abs(b) > 1e-300:
            s = -m0 / (2 * b)
            if 0 < s < 1:
                best = min(best, b * s * s + m0 * s + y0)
        return best
    disc = 4 * b * b - 12 * a * m0
    if disc < 0:
        return best
    r = math.sqrt(disc)
    for s in ((-2 * b + r) / (6 * a), (-2 * b - r) / (6 * a)):
        if 0 < s < 1:
            best = min(best, ((a * s + b) * s + m0) * s + y0)
    return best


def _find_root(f: Callable[[float], float], lo: float, hi: float, glo: float, ghi: float,
               tol: float, max_iter: int) -> float:
    """First point >= the root of a sign change glo < 0 <= ghi, within tol (secant/bisection)."""
    a, fa, b, fb = lo, glo, hi, ghi
    x_prev, f_prev = a, fa
    x_cur, f_cur = b, fb
    for _ in range(max_iter):
        if b - a <= tol:
            break
        # secant through the two latest points, safeguarded by the bracket
        denom = f_cur - f_prev
        x = x_cur - f_cur * (x_cur - x_prev) / denom if denom != 0.0 else 0.5 * (a + b)
        if not (a < x < b) or abs(x - x_cur) < 0.25 * tol:
            x = x if a < x < b else 0.5 * (a + b)
        fx = f(x)
        if fx >= 0.0:
            b, fb = x, fx
        else:
            a, fa = x, fx
        x_prev, f_prev, x_cur, f_cur = x_cur, f_cur, x, fx
        if b - a > tol and abs(x_cur - x_prev) < 0.5 * tol:
            # converged from one side: probe just past it to close the bracket
            probe = min(a + tol * 0.5, b) if fx < 0.0 else max(b - tol * 0.5, a)
            fp = f(probe)
            if fp >= 0.0:
                b, fb = probe, fp
            else:
                a, fa = probe, fp
            x_prev, f_prev, x_cur, f_cur = x_cur, f_cur, probe, fp
    return b


def _gauss4() -> tuple[np.ndarray, np.ndarray]:
    x, wts = np.polynomial.legendre.leggauss(4)
    return 0.5 * (x + 1.0), 0.5 * wts


def _build_result(sim: Simulator) -> SimulationResult:
    asm = sim.asm
    net = sim.network
    n = asm.n
    rec = [sim._rec_start, *sim._rec]
    t = np.array([r[0] for r in rec])
    X = np.array([r[1] for r in rec])
    U = np.array([r[2] for r in rec])
    modes = np.array([r[3] for r in rec], dtype=np.int8).reshape(len(rec), len(sim._elems))
    F = np.array([r[4] for r in rec], dtype=float).reshape(len(rec), len(sim._elems))
    tst = np.array([r[5] for r in rec], dtype=float).reshape(len(rec), len(sim._elems))
    tint = np.array([r[6] for r in rec], dtype=float).reshape(len(rec), len(sim._elems))
    # exact accelerations per sample, in the sample's lock configuration (vectorised)
    A = np.empty((len(rec), n))
    names = [el.name for el in sim._elems]
    keys = [r[3] for r in rec]
    for key in set(keys):
        sel = np.array([k == key for k in keys])
        cfg = asm.configuration(frozenset(nm for nm, m in zip(names, key, strict=True)
                                          if m == STUCK))
        A[sel] = X[sel] @ cfg.acc_x.T + U[sel] @ cfg.acc_u.T
    q, w = X[:, :n], X[:, n:]
    idx = net.index
    shaft = np.empty((len(t), len(net.shafts)))
    for i, s in enumerate(net.shafts):
        a = idx(s.a)
        qb = 0.0 if s.b is None else q[:, idx(s.b)]
        wb = 0.0 if s.b is None else w[:, idx(s.b)]
        shaft[:, i] = s.k * (q[:, a] - qb) + s.c * (w[:, a] - wb)
    ne = len(sim._elems)
    slip = np.empty((len(t), ne))
    torque = np.empty((len(t), ne))
    mu = np.empty((len(t), ne))
    for j, el in enumerate(sim._elems):
        sl = w[:, el.ia] - (w[:, el.ib] if el.ib >= 0 else 0.0)
        slip[:, j] = sl
        mu[:, j] = [el.friction(abs(float(x))) for x in sl]
        torque[:, j] = np.where(modes[:, j] == STUCK, tint[:, j],
                                np.where(modes[:, j] == SLIPPING, U[:, el.col], 0.0))
    ns = asm.n_sources
    src = U[:, :ns].copy()
    # ---- energy: exact-in-time bookkeeping of the piecewise-linear inputs, Hermite speeds ----
    J = asm.J
    ke = 0.5 * np.einsum("ij,j,ij->i", w, J, w)
    pe = 0.5 * np.einsum("ij,jk,ik->i", q, asm.K, q)
    gx, gw = _gauss4()
    dt = np.diff(t)
    # a step is a pair of consecutive samples with dt > 0; the input over the step ramps from
    # the start sample's u (+) to the end sample's u (-).  Event samples (dt == 0) carry the
    # post-transition inputs.
    w0, w1 = w[:-1], w[1:]
    a0, a1 = A[:-1], A[1:]
    u0, u1 = U[:-1], U[1:]
    UM = np.array([r[7] for r in rec])
    um = UM[1:]
    ub = 4.0 * um - 3.0 * u0 - u1  # u(s) = u0 + ub s + uc s^2 over each step (the hold used)
    uc = 2.0 * (u0 + u1) - 4.0 * um
    h = dt[:, None]
    p_in = np.zeros(len(dt))
    p_fr = np.zeros(len(dt))
    p_visc = np.zeros(len(dt))
    src_nodes = [idx(s.node) for s in net.sources]
    for x, wt in zip(gx, gw, strict=True):
        h00, h10, h01, h11 = (2 * x**3 - 3 * x**2 + 1, x**3 - 2 * x**2 + x, -2 * x**3 + 3 * x**2,
                              x**3 - x**2)
        ws = h00 * w0 + h10 * h * a0 + h01 * w1 + h11 * h * a1
        us = u0 + ub * x + uc * x * x
        pin = np.zeros(len(dt))
        for jj, node in enumerate(src_nodes):
            pin += us[:, jj] * ws[:, node]
        pfr = np.zeros(len(dt))
        for j, el in enumerate(sim._elems):
            rel = ws[:, el.ia] - (ws[:, el.ib] if el.ib >= 0 else 0.0)
            sliding = modes[:-1, j] == SLIPPING
            pfr += np.where(sliding, us[:, el.col] * rel, 0.0)
        p_in += wt * pin
        p_fr += wt * pfr
        p_visc += wt * np.einsum("ij,jk,ik->i", ws, asm.C, ws)
    zero = np.zeros(1)
    input_work = np.concatenate([zero, np.cumsum(p_in * dt)])
    fric = np.concatenate([zero, np.cumsum(p_fr * dt)])
    visc = np.concatenate([zero, np.cumsum(p_visc * dt)])
    # lock projections: kinetic-energy jumps at zero-length sample pairs
    jump = np.where(dt == 0.0, ke[:-1] - ke[1:] + pe[:-1] - pe[1:], 0.0)
    lock = np.concatenate([zero, np.cumsum(jump)])
    energy = EnergyTerms(ke, pe, input_work, visc, fric, lock)
    return SimulationResult(
        network_name=net.name, coordinate_names=asm.names,
        shaft_names=tuple(s.name for s in net.shafts),
        element_names=tuple(e.name for e in net.frictions),
        source_names=tuple(s.name for s in net.sources), t=t, q=q, omega=w, alpha=A,
        shaft_torque=shaft, source_torque=src, element_state=modes, slip=slip,
        element_torque=torque, tst=tst, tint=tint, normal_force=F, mu=mu, energy=energy,
        events=tuple(sim._events),
        meta={"dt": sim.options.dt, "event_tol": sim.options.event_tol,
              "tint_method": sim.options.tint_method})


def simulate(network: Network, t_end: float, options: SolverOptions | None = None,
             progress: Callable[[float], None] | None = None) -> SimulationResult:
    """Run ``network`` from its initial state to ``t_end`` and return the recorded result."""
    sim = Simulator(network, options)
    sim.advance(t_end, progress)
    return sim.result()


_ = friction_slope
