"""The simulation engine: an exponential integrator with exactly located stick-slip events.

Within one lock configuration the driveline is linear, ``X' = A X + B u(t, X)`` with
``X = [q; omega]`` and ``u`` the source torques and the sliding friction torques.  Each step
propagates the linear part exactly (matrix exponential per configuration and step size, see
:mod:`clutch_rig.assembly`) and holds ``u`` quadratically through u(t0), u(t0 + h/2), u(t0 + h)
(``input_hold="quadratic"``, the default; ``"linear"`` is the first-order hold), with the mid and
end inputs taken at a predicted state when they depend on it (predictor with ``u`` frozen): 4th
order for time-only inputs, 2nd order for slip- or speed-dependent ones, unconditionally stable
for stiff shafts.

The steps between events run in the compiled kernel :mod:`clutch_rig.physics.kernel` over the
arrays of :mod:`clutch_rig.physics.input_plan`; this module is the Python side: set-up, event
location and transitions, overrides, snapshots and the result.

Events are located inside a step, never decided by if-branches inside a right-hand side:

* LOCK: the slip of a sliding element crosses zero (sign change at the step end, or a dip found by
  cubic Hermite interpolation of slip and its derivative) -- the crossing time starts from the
  Hermite root and is refined by a safeguarded Newton iteration on exact partial steps
  (``Phi(tau)`` computed on demand) to ``SolverOptions.event_tol``; then the element locks if
  the exact constraint torque of the new configuration satisfies ``|Tint| <= Tst``, else it slips
  through in the direction of ``Tint`` (REVERSAL if that direction is new);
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

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .assembly import Assembly, Configuration, Propagator, assemble, propagator
from .divergence import DEFAULT_SPEED_LIMIT, divergence
from .errors import ConfigError, InputValidationError, SolverDivergence, UnknownElementError
from .friction import ConstantMu, LinearMu
from .network import Network, SpeedTable
from .physics import kernel as kn
from .physics.events import find_root, hermite_argmax, hermite_first_root, newton_bracket
from .physics.input_plan import InputPlan
from .physics.recording import build_result
from .result import SimulationResult, TransitionEvent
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
    """One friction element at the snapshot time.

    ``direction``: the sliding direction, +1 or -1 while SLIPPING (the sign of the slip
    omega_a - omega_b that the friction torque opposes: ``torque = direction * capacity``), 0
    while STUCK or OPEN. It is the sign of ``slip`` except just after a break-away, reversal
    or close, while |slip| is still within ``SolverOptions.arm_slip`` of 0 (there the slip may
    sit a hair on the old side; the direction is the one the element was set to slide in)."""

    name: str
    state: ClutchState
    slip: float
    torque: float  # transmitted a -> b (Nm)
    tst: float  # holding torque (Nm)
    tint: float  # shearing / constraint torque while stuck (NaN otherwise)
    normal_force: float  # N
    mu: float  # sliding coefficient at the current slip
    direction: int = 0  # +1 / -1 sliding direction while SLIPPING, 0 while STUCK or OPEN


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


class Simulator:
    """Stateful stepper of a network (the real-time node drives this).

    ``advance(dt)`` integrates by ``dt`` (in steps of ``options.dt``), locating every transition
    inside and returning the events; ``state`` is a read-only snapshot; ``set_override(name,
    value)`` replaces an input profile by a constant from the next step on (None restores it);
    ``result()`` returns the recorded :class:`SimulationResult`.

    The steps between events run in the compiled kernel (:mod:`clutch_rig.physics.kernel`) on
    the state arrays this class owns (``_fst``, ``_ist``; the attributes ``_X``, ``_u``, ... are
    views into them); Python handles the event location and transitions, overrides and output.
    """

    def __init__(self, network: Network, options: SolverOptions | None = None) -> None:
        self.network = network
        self.options = options or SolverOptions()
        self.asm: Assembly = assemble(network)
        asm = self.asm
        n, m = asm.n, asm.m
        self._n, self._m = n, m
        ne, ns = len(network.frictions), len(network.sources)
        self._ne = ne
        self._plan = InputPlan(asm)
        plan = self._plan
        self._rows_x = np.array([n + r for r in plan.rows], dtype=np.intp)
        self._nrows = len(plan.rows)
        ctl = kn.layout(n, m, ne, ns, self._nrows, plan.stack)
        ctl[kn.C_OPEN], ctl[kn.C_SLIP], ctl[kn.C_STUCK] = OPEN, SLIPPING, STUCK
        self._quad = self.options.input_hold == "quadratic"
        self._paper = self.options.tint_method == "paper"
        ctl[kn.C_QUAD], ctl[kn.C_PAPER] = int(self._quad), int(self._paper)
        ctl[kn.C_RECORD] = int(self.options.record)
        self._ctl = ctl
        self._fpar = np.zeros(kn.P_SIZE)
        self._fpar[kn.P_ARM] = self.options.arm_slip
        self._fpar[kn.P_SLIMIT] = self.options.speed_limit
        self._fst = np.zeros(int(ctl[kn.O_FST_END]))
        self._ist = np.zeros(int(ctl[kn.O_IST_END]), dtype=np.int64)
        self._wk = np.zeros(int(ctl[kn.O_WK_END]))
        self._out = np.zeros(3)

        def fv(slot: int, size: int) -> np.ndarray:
            return self._fst[int(ctl[slot]):int(ctl[slot]) + size]

        def iv(slot: int, size: int) -> np.ndarray:
            return self._ist[int(ctl[slot]):int(ctl[slot]) + size]

        # views into the state arrays (never rebound: written in place)
        self._X, self._u = fv(kn.O_X, 2 * n), fv(kn.O_U, m)
        self._alpha, self._alpha_prev = fv(kn.O_A, n), fv(kn.O_AP, n)
        self._F, self._tst = fv(kn.O_F, ne), fv(kn.O_TST, ne)
        self._tint_vec, self._tint_el = fv(kn.O_TV, ne), fv(kn.O_TE, ne)
        self._dir = fv(kn.O_DIR, ne)
        self._mode, self._armed = iv(kn.O_MODE, ne), iv(kn.O_ARM, ne)
        self._gmem_set = iv(kn.O_GMH, ne)
        self._names = tuple(e.name for e in network.frictions)
        self._side = [(network.index(e.a), -1 if e.b is None else network.index(e.b))
                      for e in network.frictions]
        self._mu = [e.friction for e in network.frictions]
        self._const_mu = [isinstance(e.friction, ConstantMu) or (
            isinstance(e.friction, LinearMu) and e.friction.slope == 0.0)
            for e in network.frictions]
        self._input_of: dict[str, tuple[str, int]] = {}
        for j, e in enumerate(network.frictions):
            self._input_of[e.input_name] = ("element", j)
        for j, s in enumerate(network.sources):
            self._input_of[s.name] = ("source", j)
        self._ovr: dict[str, float] = {}
        self._dt = self.options.dt
        self._model = (np.ascontiguousarray(np.hstack([-asm.K, -asm.C])),
                       np.ascontiguousarray(asm.S), np.ascontiguousarray(asm.J),
                       np.ascontiguousarray(asm.K))
        self._fused_key = ("engine-step", self._quad, self.options.tint_method, plan.rows)
        self._cfg_arrays: dict[frozenset[str], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        sh = network.shafts
        self._shaft_k = np.array([x.k for x in sh])
        self._shaft_c = np.array([x.c for x in sh])
        # shaft twists and twist rates [qa - qb; wa - wb] = Dsh @ X: +-1 entries, so each row
        # is the one rounded difference (all other terms are exact zeros)
        nsh = len(sh)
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
    @property
    def t(self) -> float:
        return float(self._fst[0])

    def reset(self) -> None:
        """Back to the network's initial state (overrides are kept)."""
        asm = self.asm
        self._fst[:] = 0.0
        self._ist[:] = 0
        self._X[:] = initial_state(asm)
        self._mode[:] = SLIPPING
        self._dir[:] = 1.0
        self._armed[:] = 1
        self._tint_el[:] = math.nan
        self._ap_valid = False
        self._events: list[TransitionEvent] = []
        self._last_event_t = math.nan
        self._same_t_events = 0
        self._cfg = asm.configuration(frozenset())
        stuck0 = set(self.network.initial.stuck)
        w = self._X[self._n:]
        for j, (ia, ib) in enumerate(self._side):
            F = self._force(j, 0.0)
            s = w[ia] - (w[ib] if ib >= 0 else 0.0)
            if F <= 0.0:
                self._mode[j] = OPEN
            elif self._names[j] in stuck0:
                self._mode[j] = STUCK
            else:
                self._dir[j] = 1.0 if s >= 0 else -1.0
        self._set_config(self._stuck_names(), project=True)
        zero = [j for j, (ia, ib) in enumerate(self._side) if self._mode[j] == SLIPPING and
                abs(w[ia] - (w[ib] if ib >= 0 else 0.0)) <= 1e-12]
        self._refresh()
        if zero:
            self._resolve(lock=zero, brk=[], opened=[], closed=[], record=False)
        self._refresh()
        self._alpha_prev[:] = self._alpha
        self._ap_valid = True
        self._E0 = self._energy(self._X)
        self._fpar[kn.P_ELIMIT] = self.options.energy_limit or (1e6 * self._E0 + 1e9)
        self._rec = np.empty((256, int(self._ctl[kn.C_REC_W])))
        self._kargs_t: tuple[np.ndarray, ...] = (np.empty(0),)
        self._record(force=True)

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
        if self._ovr.get(input_name) == value:
            return
        if value is None:
            self._ovr.pop(input_name, None)
        else:
            self._ovr[input_name] = value
        if kind == "element":
            self._plan.override_element(j, value)
        else:
            self._plan.override_source(j, value)
        # the next step starts from the new input (not a ramp from the old one)
        self._refresh()
        self._record()

    def overrides(self) -> dict[str, float]:
        return dict(self._ovr)

    @property
    def events(self) -> tuple[TransitionEvent, ...]:
        return tuple(self._events)

    @property
    def state(self) -> SimState:
        n = self._n
        Xc = self._X.copy()
        xl = Xc.tolist()
        q, w = Xc[:n], Xc[n:]
        asm = self.asm
        nsh = len(self._shaft_names)
        d = self._Dsh.dot(Xc)
        st = self._shaft_k * d[:nsh] + self._shaft_c * d[nsh:]
        elems = []
        Fs, tsts, tints = self._F.tolist(), self._tst.tolist(), self._tint_el.tolist()
        dl = self._dir.tolist()
        ul = self._u.tolist()
        ns = asm.n_sources
        for j, mode in enumerate(self._mode.tolist()):
            ia, ib = self._side[j]
            s = xl[n + ia] - (xl[n + ib] if ib >= 0 else 0.0)
            direction = 0
            if mode == STUCK:
                torque = tints[j]
            elif mode == SLIPPING:
                torque = ul[ns + j]
                direction = 1 if dl[j] > 0.0 else -1
            else:
                torque = 0.0
            elems.append(_frozen(ElementSnapshot, {
                "name": self._names[j], "state": _CLUTCH_STATE[mode], "slip": s,
                "torque": torque, "tst": tsts[j], "tint": tints[j], "normal_force": Fs[j],
                "mu": float(self._mu[j](abs(s))), "direction": direction}))
        return _frozen(SimState, {  # type: ignore[return-value]
            "t": self.t, "coordinate_names": asm.names, "q": q, "omega": w,
            "alpha": self._alpha.copy(), "shaft_names": self._shaft_names, "shaft_torque": st,
            "source_torque": self._u[:ns].copy(), "elements": tuple(elems),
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
        # steps end on the grid t = i * dt (anchored at t = 0): after an event inside a step the
        # remainder to the next grid point is a partial step, so samples stay aligned
        if self.options.record:
            # room for the grid steps ahead at once (capped; events and beyond grow the buffer)
            need = int(self._ist[self._ctl[kn.O_NREC]]) + min(int(duration / dt) + 8, 1 << 17)
            if need > self._rec.shape[0]:
                self._grow(need)
        k = 0
        if before_step is None and progress is None:
            k = self._run(t_stop, t_target, eps, 1 << 62)
        else:
            while self.t < t_stop:
                if before_step is not None:
                    before_step()
                k += self._run(t_stop, t_target, eps, 1 if before_step else 256 - (k & 255))
                if progress is not None and (k & 255) == 0:
                    progress(self.t)
        if k:
            self._check_divergence()
        if progress is not None:
            progress(self.t)
        return self._events[n_before:]

    def result(self, energy: bool = True) -> SimulationResult:
        """The recorded run so far as a :class:`SimulationResult`.

        ``energy=False`` skips the energy bookkeeping (about half of the assembly cost of a
        long run); every energy term is then NaN. The other arrays are the same, bit for bit."""
        rows = self._rec[:int(self._ist[self._ctl[kn.O_NREC]])]
        return build_result(self.asm, self._plan, rows, self._events,
                            {"dt": self.options.dt, "event_tol": self.options.event_tol,
                             "tint_method": self.options.tint_method}, energy)

    # ------------------------------------------------------------------ stepping -------------
    def _kargs(self) -> tuple[np.ndarray, ...]:
        """The kernel's state, plan and model arrays (in its argument order after the
        configuration arrays), built once per recording buffer (the arrays are updated in
        place; the tuple saves its rebuilding per kernel call)."""
        ka = self._kargs_t
        if ka[-1] is not self._rec:
            p = self._plan
            pk, S, J, Kmat = self._model
            ka = (self._fst, self._ist, self._ctl, self._fpar, p.el_i, p.el_f, p.src_i, p.src_f,
                  p.tab, p.prog_i, p.prog_f, pk, S, J, Kmat, self._wk, self._rec)
            self._kargs_t = ka
        return ka

    def _run(self, t_stop: float, t_target: float, eps: float, max_steps: int) -> int:
        """Up to ``max_steps`` steps (fewer at t_stop); the number taken."""
        done = 0
        out = self._out
        while done < max_steps and self.t < t_stop:
            status = kn.run(t_stop, t_target, self._dt, eps, max_steps - done, *self._step_args,
                            *self._kargs(), out)
            done += int(out[0])
            if status == kn.DONE or status == kn.MAXSTEPS:
                continue
            if status == kn.FULL:
                self._grow()
            elif status == kn.PARTIAL:
                self._step(float(out[1]), float(out[2]))
                done += 1
            else:
                self._after_step(status, float(out[1]), float(out[2]), self._prop)
        return done

    def _step(self, h: float, t_end: float) -> None:
        """One step of size h (a partial one after an event, or the last of an advance)."""
        prop = self._prop if h == self._dt else propagator(self.asm, self._cfg, h)
        Fz, Fp = self._fused(prop)
        if self.options.record and self._ist[self._ctl[kn.O_NREC]] >= self._rec.shape[0]:
            self._grow()
        so, tx, tu = self._cfg_arr
        status = kn.step_once(h, t_end, Fz, Fp, so, tx, tu, *self._kargs())
        self._after_step(status, h, t_end, prop)

    def _after_step(self, status: int, h: float, t1: float, prop: Propagator) -> None:
        if status == kn.ACCEPTED:
            return
        if status == kn.DIVERGED:
            self._check_divergence()
            return
        if status == kn.NONFINITE:
            raise SolverDivergence(f"diverged at t={t1:.9g} s: non-finite state")
        wk, ctl = self._wk, self._ctl
        o = int(ctl[kn.O_CAND])
        nc = int(wk[o])
        cands = [(_CAND[int(wk[o + 1 + 2 * c])], int(wk[o + 2 + 2 * c])) for c in range(nc)]
        if self._paper and all(c[0] == EventKind.BREAK_AWAY for c in cands):
            # the paper checks Tint once per step: break away at the step end, no location
            X1, u1, Fs1, tst1, um, a1 = self._work()
            k = len(self._cfg.stuck_order)
            tint1 = wk[int(ctl[kn.O_TI1]):int(ctl[kn.O_TI1]) + k].copy()
            self._accept(t1, X1, u1, Fs1, tst1, a1, tint1, self._alpha.copy(), um)
            self._resolve(lock=[], brk=[j for _, j in cands], opened=[], closed=[], record=True)
            return
        self._locate_and_transition(h, cands, prop)

    def _work(self) -> tuple[np.ndarray, ...]:
        """Copies of the kernel's last trial: X1, u1, F, tst, u_mid, alpha1."""
        wk, ctl = self._wk, self._ctl
        n2, m, ne = 2 * self._n, self._m, self._ne

        def w(slot: int, size: int, off: int = 0) -> np.ndarray:
            return wk[int(ctl[slot]) + off:int(ctl[slot]) + off + size].copy()

        return (w(kn.O_Y, n2), w(kn.O_U1, m), w(kn.O_F1, ne), w(kn.O_TST1, ne), w(kn.O_UM, m),
                w(kn.O_Y, self._n, n2))

    def _trial(self, X0: np.ndarray, u0: np.ndarray, t0: float, h: float, prop: Propagator
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The kernel's step without acceptance from (t0, X0, u0): X1, u1, F, tst, u_mid."""
        Fz, Fp = self._fused(prop)
        p = self._plan
        kn.trial(t0, h, X0, u0, Fz, Fp, self._mode, self._dir, self._ctl, p.el_i, p.el_f,
                p.src_i, p.src_f, p.tab, p.prog_i, p.prog_f, self._wk)
        X1, u1, Fs, tst, um, _ = self._work()
        return X1, u1, Fs, tst, um

    def _grow(self, rows: int = 0) -> None:
        """A recording buffer twice as long (at least ``rows``), the samples so far copied."""
        rec = self._rec
        new = np.empty((max(2 * rec.shape[0], rows), rec.shape[1]))
        r = int(self._ist[self._ctl[kn.O_NREC]])
        new[:r] = rec[:r]
        self._rec = new

    def _record(self, force: bool = False) -> None:
        """Append the current state as a sample (when recording, or ``force``)."""
        if not (force or self.options.record):
            return
        if self._ist[self._ctl[kn.O_NREC]] >= self._rec.shape[0]:
            self._grow()
        kn.record(self._fst, self._ist, self._ctl, self._u, self._rec)

    def _check_divergence(self) -> None:
        X = self._X
        _pk, _S, J, Kmat = self._model
        # the kernel's own compiled test first (~1 us; the numpy form below cost ~40 us of
        # every 1 ms period in the sim node, which checks after each advance); the reason is
        # worked out only for a state that fails it
        if not kn.diverged(X, J, Kmat, self._fpar):
            return
        why = divergence(self._energy(X), float(self._fpar[kn.P_ELIMIT]), X[self._n:],
                         self.options.speed_limit)
        raise SolverDivergence(f"diverged at t={self.t:.9g} s: "
                               f"{why or 'energy or speed at its bound (kernel test)'}")

    # ------------------------------------------------------------------ internals ------------
    def _stuck_names(self) -> frozenset[str]:
        return frozenset(self._names[j] for j in range(self._ne) if self._mode[j] == STUCK)

    def _force(self, j: int, t: float) -> float:
        p = self._plan
        return float(kn.normal_force(p.el_i, p.el_f, p.prog_i, p.prog_f, p.tab, j, t,
                                    np.zeros(p.stack)))

    def _set_config(self, stuck: frozenset[str], project: bool) -> None:
        cfg = self.asm.configuration(stuck)
        self._cfg = cfg
        # do the inputs depend on the state in this configuration (slip-dependent friction of a
        # sliding element, speed-dependent torque source)?
        dep = self._plan.speed_sources or any(
            self._mode[j] == SLIPPING and not self._const_mu[j] for j in range(self._ne))
        self._state_free = not dep
        self._ctl[kn.C_DEP] = int(dep)
        self._ctl[kn.C_K] = len(cfg.stuck_order)
        arr = self._cfg_arrays.get(stuck)
        if arr is None:
            arr = (np.array(cfg.stuck_order, dtype=np.int64), np.ascontiguousarray(cfg.tint_x),
                   np.ascontiguousarray(cfg.tint_u))
            self._cfg_arrays[stuck] = arr
        self._cfg_arr = arr
        self._prop: Propagator = propagator(self.asm, cfg, self.options.dt)
        self._step_args = (*self._fused(self._prop), *arr)
        if project:
            n = self._n
            self._X[n:] = cfg.proj @ self._X[n:]

    def _inputs(self, t: float, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """u(t, X), the normal forces and the holding torques (stuck: -1, see _holding) for the
        current modes, by the kernel's input evaluation."""
        p = self._plan
        wv = np.zeros(2 * self._nrows)
        if not self._state_free:
            wv[:self._nrows] = X[self._rows_x]
        u, um = np.zeros(self._m), np.zeros(self._m)
        Fs, tst = np.zeros(self._ne), np.zeros(self._ne)
        kn.eval_inputs(t, t, wv, not self._state_free, False, self._mode, self._dir, self._ctl,
                      p.el_i, p.el_f, p.src_i, p.src_f, p.tab, p.prog_i, p.prog_f,
                      np.zeros(p.stack), u, um, Fs, tst)
        return u, Fs, tst

    def _holding(self, tint: np.ndarray, Fs: np.ndarray, tst: np.ndarray) -> None:
        so = self._cfg_arrays_of(self._cfg)[0]
        kn.holding(np.ascontiguousarray(tint, dtype=float), len(so), Fs, tst, so,
                  self._plan.el_i, self._plan.el_f)

    def _cfg_arrays_of(self, cfg: Configuration) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        arr = self._cfg_arrays.get(cfg.stuck)
        if arr is None:
            arr = (np.array(cfg.stuck_order, dtype=np.int64), np.ascontiguousarray(cfg.tint_x),
                   np.ascontiguousarray(cfg.tint_u))
            self._cfg_arrays[cfg.stuck] = arr
        return arr

    def _tint(self, X: np.ndarray, u: np.ndarray, alpha_prev: np.ndarray) -> np.ndarray:
        cfg = self._cfg
        if not cfg.stuck_order:
            return np.zeros(0)
        if not self._paper:
            return cfg.tint_x.dot(X) + cfg.tint_u.dot(u)
        so = self._cfg_arrays_of(cfg)[0]
        out = np.empty(len(so))
        pk, S, J, _ = self._model
        kn.paper_tint(np.ascontiguousarray(X), np.ascontiguousarray(u),
                     np.ascontiguousarray(alpha_prev), len(so), so, pk, S, J, self._plan.el_i,
                     out)
        return out

    def _refresh(self) -> None:
        """Recompute u, forces, accelerations, Tint, Tst at the current (t, X)."""
        X = self._X
        u, Fs, tst = self._inputs(self.t, X)
        self._u[:] = u
        self._F[:] = Fs
        cfg = self._cfg
        self._alpha[:] = cfg.acc_x.dot(X) + cfg.acc_u.dot(u)
        tint = self._tint(X, u, self._alpha_prev if self._ap_valid else self._alpha)
        self._holding(tint, Fs, tst)
        self._tst[:] = tst
        self._set_tint(tint)

    def _set_tint(self, tint: np.ndarray) -> None:
        self._tint_vec[:len(tint)] = tint
        self._tint_el[:] = math.nan
        for k, j in enumerate(self._cfg.stuck_order):
            self._tint_el[j] = tint[k]

    def _energy(self, X: np.ndarray) -> float:
        n = self._n
        q, w = X[:n], X[n:]
        with np.errstate(all="ignore"):
            return 0.5 * float(w @ (self.asm.J * w)) + 0.5 * float(q @ (self.asm.K @ q))

    def _acc(self) -> np.ndarray:
        """Exact accelerations at the current (t, X, u) (kept current by every update)."""
        return self._alpha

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
            # stored transposed: the kernel's mat-vec runs column by column (kernel.matvec_t)
            f = (np.ascontiguousarray(np.vstack(blocks).T), np.ascontiguousarray(Fp.T))
            prop.aux[self._fused_key] = f
        return f  # type: ignore[return-value]

    def _accept(self, t: float, X: np.ndarray, u: np.ndarray, Fs: np.ndarray, tst: np.ndarray,
                a: np.ndarray | None, tint: np.ndarray, a_prev: np.ndarray, um: np.ndarray
                ) -> None:
        """Accept a located (partial) step computed in Python's event handling."""
        # 0 * x is 0 for every finite x and NaN for inf / NaN: one cheap finiteness test
        if not math.isfinite(X.dot(np.zeros(X.size))):
            raise SolverDivergence(f"diverged at t={t:.9g} s: non-finite state")
        self._fst[0] = t
        self._X[:] = X
        self._u[:] = u
        self._F[:] = Fs
        self._tst[:] = tst
        self._alpha_prev[:] = a_prev
        self._ap_valid = True
        cfg = self._cfg
        self._alpha[:] = (cfg.acc_x.dot(X) + cfg.acc_u.dot(u)) if a is None else a
        self._set_tint(tint)
        if self.options.record:
            if self._ist[self._ctl[kn.O_NREC]] >= self._rec.shape[0]:
                self._grow()
            kn.record(self._fst, self._ist, self._ctl, um, self._rec)
        i = int(self._ctl[kn.O_NSTEP])
        self._ist[i] += 1
        if self._ist[i] & 127 == 0:
            self._check_divergence()

    # ---------------------------------------------------------------- event location --------
    def _event_gd(self, kind: EventKind, j: int, X: np.ndarray, u: np.ndarray, Fs: np.ndarray,
                  tst: np.ndarray, a_prev: np.ndarray, du: np.ndarray, dtst: float
                  ) -> tuple[float, float]:
        """Event function (negative before, >= 0 at / after the event) and its time derivative
        at a state of the current configuration (exact for a lock; inputs taken linear over the
        step, as the integrator does, for a break-away)."""
        ia, ib = self._side[j]
        n = self._n
        cfg = self._cfg
        alpha = cfg.acc_x.dot(X) + cfg.acc_u.dot(u)
        d = self._dir[j]
        if kind == EventKind.LOCK:
            s = d * (X[n + ia] - (X[n + ib] if ib >= 0 else 0.0))
            ds = d * (alpha[ia] - (alpha[ib] if ib >= 0 else 0.0))
            return -float(s), -float(ds)
        k = cfg.stuck_order.index(j)
        tint = self._tint(X, u, a_prev)
        self._holding(tint, Fs, tst)
        tk = float(tint[k])
        tx = cfg.tint_x[k]
        dT = float(tx[:n] @ X[n:] + tx[n:] @ alpha + cfg.tint_u[k] @ du)
        sg = 1.0 if tk >= 0 else -1.0
        return abs(tk) - float(tst[j]), sg * dT - dtst

    def _locate_and_transition(self, h: float, cands: list[tuple[EventKind, int]],
                               prop_full: Propagator) -> None:
        t0, X0, u0, a0 = self.t, self._X.copy(), self._u.copy(), self._acc().copy()
        F0, tst0 = self._F.copy(), self._tst.copy()
        asm, cfg = self.asm, self._cfg
        tol = self.options.event_tol
        memo: dict[float, tuple] = {}

        def trial(tau: float) -> tuple:
            r = memo.get(tau)
            if r is None:
                p = prop_full if tau == h else propagator(asm, cfg, tau, cache=False)
                r = self._trial(X0, u0, t0, tau, p)
                memo[tau] = r
            return r

        X1, u1, Fs1, tst1, um1 = trial(h)
        if cfg.stuck_order:
            self._holding(self._tint(X1, u1, a0), Fs1, tst1)
        du = (u1 - u0) / h

        roots: list[tuple[float, EventKind, int]] = []
        for kind, j in cands:
            if kind in (EventKind.OPEN, EventKind.CLOSE):
                f = functools.partial(self._fn_open_close, kind, j, t0)
                glo = f(0.0)
                if glo >= 0.0:
                    roots.append((0.0, kind, j))
                    continue
                ghi = f(h)
                if ghi < 0.0:
                    continue
                roots.append((find_root(f, 0.0, h, glo, ghi, tol,
                                        self.options.max_event_iterations), kind, j))
                continue
            dtst = (tst1[j] - tst0[j]) / h if kind == EventKind.BREAK_AWAY else 0.0

            def fg(tau: float, kind: EventKind = kind, j: int = j, dtst: float = dtst
                   ) -> tuple[float, float]:
                if tau == 0.0:
                    return self._event_gd(kind, j, X0, u0, F0.copy(), tst0.copy(), a0, du, dtst)
                X, u, Fs, tst, _ = trial(tau)
                return self._event_gd(kind, j, X, u, Fs, tst.copy(), a0, du, dtst)

            g0, dg0 = fg(0.0)
            lo = 0.0
            if g0 >= 0.0 and kind == EventKind.LOCK and not self._armed[j]:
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
                s_m = hermite_argmax(g0, dg0 * h, g1, dg1 * h)
                if s_m is None:
                    continue
                gm, _ = fg(s_m * h)
                if gm < 0.0:
                    continue
                hi, g1 = s_m * h, gm
            guess = hermite_first_root(g0, dg0 * h, g1_full, dg1 * h, hi / h) * h
            tau = newton_bracket(fg, lo, hi, g0, g1, guess, tol,
                                 self.options.max_event_iterations,
                                 exact=(kind == EventKind.LOCK))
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
        by_kind: dict[EventKind, list[int]] = {k: [] for k in _CAND.values()}
        for k, j in group:
            by_kind[k].append(j)
        if self.t == self._last_event_t:
            self._same_t_events += 1
            if self._same_t_events > 100:
                raise SolverDivergence(
                    f"more than 100 transitions at t={self.t:.9g} s (Zeno chatter)")
        else:
            self._last_event_t, self._same_t_events = self.t, 0
        self._resolve(lock=by_kind[EventKind.LOCK], brk=by_kind[EventKind.BREAK_AWAY],
                      opened=by_kind[EventKind.OPEN], closed=by_kind[EventKind.CLOSE],
                      record=True)

    def _fn_open_close(self, kind: EventKind, j: int, t0: float, tau: float) -> float:
        """OPEN: event once F <= 0; CLOSE: event once F > 0 (strictly)."""
        F = self._force(j, t0 + tau)
        if kind == EventKind.OPEN:
            return -F
        return F if F > 0.0 else F - 1e-30

    def _resolve(self, lock: list[int], brk: list[int], opened: list[int], closed: list[int],
                 record: bool) -> None:
        """Apply the transitions found at the current time (one rule: :func:`next_state`)."""
        n = self._n
        t = self.t
        X = self._X.copy()
        w = X[n:]
        ev: list[TransitionEvent] = []
        mode, dirs = self._mode, self._dir
        self._state_free = False  # modes change below; recomputed by _set_config
        tint_now = dict(zip((self._names[j] for j in self._cfg.stuck_order),
                            (float(x) for x in self._tint_vec), strict=False))
        for j in opened:
            name = self._names[j]
            ev.append(TransitionEvent(t, name, EventKind.OPEN, tint_now.get(name, math.nan), 0.0))
            mode[j] = OPEN
        for j in closed:
            ia, ib = self._side[j]
            s = w[ia] - (w[ib] if ib >= 0 else 0.0)
            ev.append(TransitionEvent(t, self._names[j], EventKind.CLOSE, math.nan, 0.0))
            mode[j] = SLIPPING
            dirs[j] = 1.0 if s >= 0 else -1.0
            self._armed[j] = 1
            if abs(s) <= 1e-12 * max(1.0, float(np.max(np.abs(w)))):
                lock = [*lock, j]
        for j in brk:
            tb = tint_now.get(self._names[j], 0.0)
            ev.append(TransitionEvent(t, self._names[j], EventKind.BREAK_AWAY, tb,
                                      float(self._tst[j])))
            mode[j] = SLIPPING
            dirs[j] = 1.0 if tb >= 0 else -1.0
            self._armed[j] = 0
        prev_stuck = {j for j in range(self._ne) if mode[j] == STUCK}
        trial = prev_stuck | set(lock)
        # the paper's Tint uses the previous step's accelerations; a repeated transition at the
        # same instant (a lock that slipped through a moment ago) has no step in between, so the
        # latest accelerations are the current ones (without this a marginal paper-method lock,
        # |Tint| a hair above Tst, is retried with the same numbers until the Zeno guard trips)
        retry = self._same_t_events > 0 and self.t == self._last_event_t
        use_prev = self._paper and self._ap_valid and not retry
        alpha_prev = (self._alpha_prev if use_prev else self._acc()).copy()
        while True:
            for j in trial:
                mode[j] = STUCK
            stuck = frozenset(self._names[j] for j in trial)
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
            name = self._names[worst]
            tk = float(tint[k])
            newdir = 1.0 if tk >= 0 else -1.0
            trial.discard(worst)
            mode[worst] = SLIPPING if Fs[worst] > 0.0 else OPEN
            if worst in prev_stuck:
                ev.append(TransitionEvent(t, name, EventKind.BREAK_AWAY, tk, float(tst[worst])))
            elif newdir != dirs[worst]:
                ev.append(TransitionEvent(t, name, EventKind.REVERSAL, tk, float(tst[worst])))
            self._armed[worst] = 0
            dirs[worst] = newdir
        for k, j in enumerate(cfg.stuck_order):
            if j not in prev_stuck:
                ev.append(TransitionEvent(t, self._names[j], EventKind.LOCK, float(tint[k]),
                                          float(tst[j])))
        self._set_config(stuck, project=True)
        self._gmem_set[:] = 0
        self._refresh()
        if record:
            self._events.extend(sorted(ev, key=lambda e: e.element))
            self._record()


#: the kernel's candidate codes as the event kinds they may become
_CAND = {kn.CAND_LOCK: EventKind.LOCK, kn.CAND_BREAK: EventKind.BREAK_AWAY,
         kn.CAND_OPEN: EventKind.OPEN, kn.CAND_CLOSE: EventKind.CLOSE}


def simulate(network: Network, t_end: float, options: SolverOptions | None = None,
             progress: Callable[[float], None] | None = None) -> SimulationResult:
    """Run ``network`` from its initial state to ``t_end`` and return the recorded result."""
    sim = Simulator(network, options)
    sim.advance(t_end, progress)
    return sim.result()
