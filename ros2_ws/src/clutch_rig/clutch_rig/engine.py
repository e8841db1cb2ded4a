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
arrays of :mod:`clutch_rig.physics.input_plan` and :mod:`clutch_rig.physics.kstate`; this module is
the Python side that ties them together: set-up, overrides, and at a flagged step the event
location (:mod:`clutch_rig.physics.locate`, pure functions over event functions evaluated on
exact partial steps) and the transitions (:mod:`clutch_rig.physics.transitions`, one function:
modes in, modes and events out); snapshots (:mod:`clutch_rig.physics.snapshot`) and the result
(:mod:`clutch_rig.physics.recording`) are built elsewhere too.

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

import math
from collections.abc import Callable, Mapping

import numpy as np

from .assembly import Assembly, Propagator, assemble, propagator
from .errors import InputValidationError, SolverDivergence
from .friction import ConstantMu, LinearMu
from .network import Network
from .physics import kernel as kn
from .physics.evaluate import Evaluator, StepProbe
from .physics.guard import DivergenceGuard
from .physics.initial import initial_modes, initial_state, slips
from .physics.input_plan import InputPlan
from .physics.kstate import KernelState, grid_target
from .physics.locate import earliest, event_roots
from .physics.options import SolverOptions
from .physics.overrides import Overrides
from .physics.recording import build_result
from .physics.snapshot import ElementSnapshot, LiveValues, SimState, Snapshotter
from .physics.stepmats import fused, partial_fused
from .physics.transitions import Evaluation, Instant, SameInstant, resolve
from .result import SimulationResult, TransitionEvent
from .state import ClutchState, EventKind

__all__ = [
    "ElementSnapshot",
    "SimState",
    "Simulator",
    "SolverOptions",
    "initial_state",
    "simulate",
]

OPEN, SLIPPING, STUCK = int(ClutchState.OPEN), int(ClutchState.SLIPPING), int(ClutchState.STUCK)
#: the kernel's candidate codes as the event kinds they may become
_CAND = {kn.CAND_LOCK: EventKind.LOCK, kn.CAND_BREAK: EventKind.BREAK_AWAY,
         kn.CAND_OPEN: EventKind.OPEN, kn.CAND_CLOSE: EventKind.CLOSE}


class Simulator:
    """Stateful stepper of a network (the real-time node drives this).

    ``advance(dt)`` integrates by ``dt`` (in steps of ``options.dt``), locating every transition
    inside and returning the events; ``state`` is a read-only snapshot; ``set_override(name,
    value)`` replaces an input profile by a constant from the next step on (None restores it);
    ``result()`` returns the recorded :class:`SimulationResult`.

    The steps between events run in the compiled kernel (:mod:`clutch_rig.physics.kernel`) on
    the arrays of a :class:`~clutch_rig.physics.kstate.KernelState` (``self._k``); Python
    handles the event location and transitions, overrides and output.
    """

    def __init__(self, network: Network, options: SolverOptions | None = None) -> None:
        self.network = network
        self.options = o = options or SolverOptions()
        self.asm: Assembly = assemble(network)
        asm = self.asm
        self._n, self._m, self._ne = asm.n, asm.m, len(network.frictions)
        self._ns = len(network.sources)
        self._plan = plan = InputPlan(asm)
        self._rows_x = np.array([asm.n + r for r in plan.rows], dtype=np.intp)
        self._quad, self._paper = o.input_hold == "quadratic", o.tint_method == "paper"
        self._k = KernelState(plan, asm.n, asm.m, self._ne, len(network.sources),
                              quad=self._quad, paper=self._paper, record=o.record,
                              arm_slip=o.arm_slip, speed_limit=o.speed_limit)
        self._names = tuple(e.name for e in network.frictions)
        self._side = [(network.index(e.a), -1 if e.b is None else network.index(e.b))
                      for e in network.frictions]
        self._const_mu = [isinstance(e.friction, ConstantMu) or (
            isinstance(e.friction, LinearMu) and e.friction.slope == 0.0)
            for e in network.frictions]
        self._ovr = Overrides(network, plan)
        self._dt = o.dt
        self._model = (np.ascontiguousarray(np.hstack([-asm.K, -asm.C])),
                       np.ascontiguousarray(asm.S), np.ascontiguousarray(asm.J),
                       np.ascontiguousarray(asm.K))
        self._fused_key = ("engine-step", self._quad, o.tint_method, plan.rows)
        self._ev = Evaluator(plan, self._model, self._rows_x, asm.m, self._ne, self._paper,
                             self._side)
        self._snap = Snapshotter(network, asm.names, self._k, plan)
        self._guard = DivergenceGuard(asm, self._model[2], self._model[3], self._k.fpar,
                                      o.speed_limit)
        self._same_t = SameInstant()
        self.reset()

    # ------------------------------------------------------------------ public API -----------
    @property
    def t(self) -> float:
        return float(self._k.fst[0])

    def reset(self) -> None:
        """Back to the network's initial state (overrides are kept)."""
        k = self._k
        k.clear()
        k.X[:] = initial_state(self.asm)
        k.armed[:] = 1
        k.tint_el[:] = math.nan
        self._ap_valid = False
        self._events: list[TransitionEvent] = []
        self._same_t.clear()
        w = k.X[self._n:]
        k.mode[:], k.dir[:] = initial_modes(self._names, self.network.initial.stuck,
                                            slips(self._side, w),
                                            [self._force(j, 0.0) for j in range(self._ne)])
        self._set_config(self._stuck_names(), project=True)
        zero = [j for j, s in enumerate(slips(self._side, w))
                if k.mode[j] == SLIPPING and abs(s) <= 1e-12]
        self._refresh()
        if zero:
            self._resolve(lock=zero, brk=[], opened=[], closed=[], record=False)
        self._refresh()
        k.alpha_prev[:] = k.alpha
        self._ap_valid = True
        k.fpar[kn.P_ELIMIT] = self.options.energy_limit or (1e6 * self._guard.energy(k.X) + 1e9)
        k.record(k.u, force=True)

    def set_override(self, input_name: str, value: float | None) -> None:
        """Replace the named input (element normal force / pressure, or torque source value
        before its gain) by a constant from the next step on; ``None`` restores the profile."""
        self.set_overrides({input_name: value})

    def set_overrides(self, values: Mapping[str, float | None]) -> None:
        """:meth:`set_override` for several inputs at once (a controller's commands of one
        period): all checked before any is applied, and the inputs, accelerations and torques
        at the current state recomputed once for all of them, not once per input."""
        if self._ovr.set_many(values):
            # the next step starts from the new inputs (not a ramp from the old ones)
            self._refresh()
            self._k.record(self._k.u)

    def overrides(self) -> dict[str, float]:
        return self._ovr.active()

    @property
    def events(self) -> tuple[TransitionEvent, ...]:
        return tuple(self._events)

    @property
    def state(self) -> SimState:
        return self._snap.take(self._cfg.stuck)

    def live_values(self) -> LiveValues:
        """The state as numbers, read in place (:class:`~clutch_rig.physics.snapshot.LiveValues`):
        for a loop that outputs the state every period without building a :attr:`state`."""
        return self._snap.live()

    def advance(self, duration: float, progress: Callable[[float], None] | None = None,
                before_step: Callable[[], None] | None = None) -> list[TransitionEvent]:
        """Advance the model by ``duration`` seconds; return the transitions located inside.

        ``progress(t)`` is called every 256 steps and at the end; ``before_step()`` before every
        physics step (the real-time runtime applies the commands received meanwhile there)."""
        if not (math.isfinite(duration) and duration >= 0):
            raise InputValidationError("advance: duration must be finite and >= 0")
        n_before = len(self._events)
        dt = self._dt
        t_target, eps, t_stop = grid_target(self.t, duration, dt)
        # steps end on the grid t = i * dt (anchored at t = 0): after an event inside a step the
        # remainder to the next grid point is a partial step, so samples stay aligned
        if self.options.record:
            # room for the grid steps ahead at once (capped; events and beyond grow the buffer)
            self._k.reserve(min(int(duration / dt) + 8, 1 << 17))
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
            self._guard.check(self._k.X, self.t)
        if progress is not None:
            progress(self.t)
        return self._events[n_before:]

    def recorded_rows(self) -> np.ndarray:
        """The samples recorded so far, one row each as the kernel wrote it (the layout of
        :mod:`clutch_rig.physics.recording`), as a read-only view: for a reader of a few
        columns of a long run that does not need the whole :meth:`result`."""
        view = self._k.rows().view()
        view.flags.writeable = False
        return view

    def result(self, energy: bool = True) -> SimulationResult:
        """The recorded run so far as a :class:`SimulationResult`.

        ``energy=False`` skips the energy bookkeeping (about half of the assembly cost of a
        long run); every energy term is then NaN. The other arrays are the same, bit for bit."""
        o = self.options
        return build_result(self.asm, self._plan, self._k.rows(), self._events,
                            {"dt": o.dt, "event_tol": o.event_tol, "tint_method": o.tint_method},
                            energy)

    # ------------------------------------------------------------------ stepping -------------
    def _run(self, t_stop: float, t_target: float, eps: float, max_steps: int) -> int:
        """Up to ``max_steps`` steps (fewer at t_stop); the number taken."""
        done = 0
        out = self._k.out
        while done < max_steps and self.t < t_stop:
            status = kn.run(t_stop, t_target, self._dt, eps, max_steps - done, *self._step_args,
                            *self._k.kargs(self._model), out)
            done += int(out[0])
            if status == kn.DONE:  # t reached t_stop
                break
            if status == kn.MAXSTEPS:
                continue
            if status == kn.FULL:
                self._k.grow()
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
        self._k.ensure_room()
        status = kn.step_once(h, t_end, Fz, Fp, *self._cfg_arr, *self._k.kargs(self._model))
        self._after_step(status, h, t_end, prop)

    def _after_step(self, status: int, h: float, t1: float, prop: Propagator) -> None:
        if status == kn.ACCEPTED:
            return
        if status == kn.DIVERGED:
            self._guard.check(self._k.X, self.t)
            return
        if status == kn.NONFINITE:
            raise SolverDivergence(f"diverged at t={t1:.9g} s: non-finite state")
        cands = [(_CAND[c], j) for c, j in self._k.candidates()]
        if self._paper and all(c[0] == EventKind.BREAK_AWAY for c in cands):
            # the paper checks Tint once per step: break away at the step end, no location
            X1, u1, Fs1, tst1, um, a1 = self._k.work()
            tint1 = self._k.tint1(len(self._cfg.stuck_order))
            self._accept(t1, X1, u1, Fs1, tst1, a1, tint1, self._k.alpha.copy(), um)
            self._resolve(lock=[], brk=[j for _, j in cands], opened=[], closed=[], record=True)
            return
        self._locate_and_transition(h, cands, prop)

    # ------------------------------------------------------------------ internals ------------
    def _stuck_names(self) -> frozenset[str]:
        return frozenset(self._names[j] for j in range(self._ne) if self._k.mode[j] == STUCK)

    def _force(self, j: int, t: float) -> float:
        return self._ev.force(j, t)

    def _set_config(self, stuck: frozenset[str], project: bool) -> None:
        cfg = self.asm.configuration(stuck)
        self._cfg = cfg
        # do the inputs depend on the state in this configuration (slip-dependent friction of a
        # sliding element, speed-dependent torque source)?
        k = self._k
        modes = k.mode.tolist()
        dep = self._plan.speed_sources or any(
            modes[j] == SLIPPING and not self._const_mu[j] for j in range(self._ne))
        self._state_free = not dep
        k.ctl[kn.C_DEP] = int(dep)
        k.ctl[kn.C_NP] = self._plan.predicted_rows([md == SLIPPING for md in modes])
        # the inputs of z and of the step matrices (kernel.active_inputs)
        self._act = act = kn.active_inputs(self._ns, modes, SLIPPING)
        k.ctl[kn.C_MA] = len(act)
        k.ctl[kn.C_SIZE:kn.C_SIZE + len(act)] = act
        k.ctl[kn.C_K] = len(cfg.stuck_order)
        k.ctl[kn.C_R] = cfg.dof
        k.ctl[kn.C_YS], k.ctl[kn.C_YA], _ = kn.y_layout(self._n, cfg.dof, len(cfg.stuck_order),
                                                      self._paper, self._ne)
        k.state_written()  # another configuration's reduced coordinates (and X projected below)
        self._cfg_arr = self._ev.cfg_arrays(cfg)
        k.tt = self._cfg_arr[3]
        self._prop: Propagator = propagator(self.asm, cfg, self.options.dt)
        self._step_args = (*self._fused(self._prop), *self._cfg_arr)
        if project:
            k.X[self._n:] = cfg.proj @ k.X[self._n:]

    def _refresh(self) -> None:
        """Recompute u, forces, accelerations, Tint, Tst at the current (t, X)."""
        self._ev.refresh(self.t, self._k, self._cfg, not self._state_free, self._ap_valid)

    def _fused(self, prop: Propagator) -> tuple[np.ndarray, np.ndarray]:
        """The kernel's step matrices of a propagator of the current configuration."""
        return fused(self.asm, prop, self._cfg, self._quad, self._paper, self._rows_x, self._m,
                     self._fused_key, self._act)

    def _accept(self, t: float, X: np.ndarray, u: np.ndarray, Fs: np.ndarray, tst: np.ndarray,
                a: np.ndarray | None, tint: np.ndarray, a_prev: np.ndarray, um: np.ndarray
                ) -> None:
        """Accept a located (partial) step computed in Python's event handling."""
        # 0 * x is 0 for every finite x and NaN for inf / NaN: one cheap finiteness test
        if not math.isfinite(X.dot(np.zeros(X.size))):
            raise SolverDivergence(f"diverged at t={t:.9g} s: non-finite state")
        self._ap_valid = True
        cfg = self._cfg
        alpha = (cfg.acc_x.dot(X) + cfg.acc_u.dot(u)) if a is None else a
        if self._k.accept(t, X, u, Fs, tst, alpha, tint, a_prev, um, cfg.stuck_order) & 127 == 0:
            self._guard.check(self._k.X, self.t)

    # ---------------------------------------------------------------- event location --------
    def _locate_and_transition(self, h: float, cands: list[tuple[EventKind, int]],
                               prop_full: Propagator) -> None:
        k, cfg, t0 = self._k, self._cfg, self.t
        a0 = k.alpha.copy()
        probe = StepProbe(h, (t0, k.X.copy(), k.u.copy(), a0, k.F.copy(), k.tst.copy()),
                          self._fused(prop_full),
                          lambda tau: partial_fused(self.asm, cfg, tau, self._quad, self._paper,
                                                    self._rows_x, self._m, self._act), k.trial)
        X1, u1, Fs1, tst1, _ = probe.trial(h)
        if cfg.stuck_order:
            self._ev.holding(self._ev.tint(X1, u1, a0, cfg), Fs1, tst1, cfg)
        tol = self.options.event_tol
        roots = event_roots(probe.candidates(self._ev, cfg, cands, k.dir, k.armed, self._force), h,
                            tol, self.options.max_event_iterations)
        tau_star, by_kind = earliest(roots, tol) if roots else (h, {})
        if not roots or tau_star > 0.0:
            # the step up to the first event (the whole step: a false alarm of the interior
            # checks)
            X, u, Fs, tst, um = probe.trial(tau_star)
            tint = self._ev.tint(X, u, a0, cfg)
            self._ev.holding(tint, Fs, tst, cfg)
            self._accept(t0 + tau_star, X, u, Fs, tst, None, tint, a0, um)
        if not roots:
            return
        self._same_t.note(self.t)
        self._resolve(lock=by_kind[EventKind.LOCK], brk=by_kind[EventKind.BREAK_AWAY],
                      opened=by_kind[EventKind.OPEN], closed=by_kind[EventKind.CLOSE],
                      record=True)

    def _resolve(self, lock: list[int], brk: list[int], opened: list[int], closed: list[int],
                 record: bool) -> None:
        """Apply the transitions found at the current time (:func:`physics.transitions.resolve`)
        and move to the resulting configuration."""
        k, n, t = self._k, self._n, self.t
        X = k.X.copy()
        self._state_free = False  # modes change below; recomputed by _set_config
        tint_now = dict(zip((self._names[j] for j in self._cfg.stuck_order),
                            (float(x) for x in k.tint_vec), strict=False))
        # the paper's Tint uses the previous step's accelerations; a repeated transition at the
        # same instant (a lock that slipped through a moment ago) has no step in between, so the
        # latest accelerations are the current ones (without this a marginal paper-method lock,
        # |Tint| a hair above Tst, is retried with the same numbers until the Zeno guard trips)
        use_prev = self._paper and self._ap_valid and not self._same_t.retry(t)
        alpha_prev = (k.alpha_prev if use_prev else k.alpha).copy()

        def evaluate(modes: np.ndarray, dirs: np.ndarray, stuck: frozenset[int]) -> Evaluation:
            return self._ev.joint(self.asm, t, X, modes, dirs, k.ctl, self._names, stuck,
                                  alpha_prev)

        out = resolve(Instant(t, X[n:], lock, brk, opened, closed, tint_now, k.tst),
                      self._names, self._side, k.mode, k.dir, k.armed, evaluate)
        k.mode[:], k.dir[:], k.armed[:] = out.modes, out.dirs, out.armed
        self._set_config(frozenset(self._names[j] for j in out.stuck), project=True)
        k.gmem_set[:] = 0
        self._refresh()
        if record:
            self._events.extend(sorted(out.events, key=lambda e: e.element))
            k.record(k.u)


def simulate(network: Network, t_end: float, options: SolverOptions | None = None,
             progress: Callable[[float], None] | None = None) -> SimulationResult:
    """Run ``network`` from its initial state to ``t_end`` and return the recorded result."""
    sim = Simulator(network, options)
    sim.advance(t_end, progress)
    return sim.result()
