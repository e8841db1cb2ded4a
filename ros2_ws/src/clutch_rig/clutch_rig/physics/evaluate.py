"""The physics of a lock configuration at one state, for the Python side's event handling.

:class:`Evaluator` evaluates, by the kernel's compiled functions, what the engine needs at an
event candidate or a transition: the inputs u(t, X) with the normal forces, the exact (or the
paper's) constraint torques Tint of the stuck elements, their holding torques Tst, and the event
functions of a lock or break-away with their time derivatives (:meth:`Evaluator.event_gd`).
:class:`StepProbe` is the flagged step seen from its start: exact partial steps ``trial(tau)``
(memoised; the step matrices of each tau from :func:`clutch_rig.physics.stepmats.partial_fused`)
and the candidates' event functions over them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ..assembly import Assembly, Configuration
from ..state import EventKind
from . import kernel as kn
from .input_plan import InputPlan
from .kstate import KernelState
from .locate import Candidate
from .transitions import Evaluation

__all__ = ["Evaluator", "StepProbe", "Trial"]

#: a trial step: X1, u1, F, tst, u_mid
Trial = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


class Evaluator:
    """Inputs, constraint and holding torques and event functions of one simulator's network
    (``model``: the kernel's [-K, -C], S, J, K)."""

    def __init__(self, plan: InputPlan, model: tuple[np.ndarray, ...], rows_x: np.ndarray,
                 m: int, ne: int, paper: bool, side: Sequence[tuple[int, int]]) -> None:
        self._plan, self._model, self._rows_x = plan, model, rows_x
        self._m, self._ne, self._paper, self._side = m, ne, paper, side
        self._arrays: dict[frozenset[str], tuple[np.ndarray, ...]] = {}
        # scratch of refresh(): speeds, mid-step inputs, the programs' stack
        self._scratch = (np.zeros(2 * len(rows_x)), np.zeros(m), np.zeros(plan.stack))
        # of event_gd(): accelerations, constraint torques, the two results
        n = model[2].shape[0]
        self._gd_scratch = (np.zeros(n), np.zeros(max(ne, 1)), np.zeros(2))
        # of joint(): the projected state, speeds, inputs, mid-step inputs, the programs' stack
        self._joint_scratch = (np.zeros(2 * n), np.zeros(2 * len(rows_x)), np.zeros(m),
                               np.zeros(m), np.zeros(plan.stack))

    def cfg_arrays(self, cfg: Configuration) -> tuple[np.ndarray, ...]:
        """The kernel's arrays of a configuration (kept): stuck order, tint_x on the reduced
        speeds and the accelerations ([tint_x's speed part @ T, its acceleration part]),
        tint_u, and T.T padded (the kernel's reduced coordinates, see physics.kernel)."""
        arr = self._arrays.get(cfg.stuck)
        if arr is None:
            n = cfg.T.shape[0]
            txr = np.hstack([cfg.tint_x[:, :n] @ cfg.T, cfg.tint_x[:, n:]])
            TT = np.zeros((cfg.dof, -(-n // 8) * 8))  # zero columns: see kernel._to_full
            TT[:, :n] = cfg.T.T
            arr = (np.array(cfg.stuck_order, dtype=np.int64), np.ascontiguousarray(txr),
                   np.ascontiguousarray(cfg.tint_u), TT)
            self._arrays[cfg.stuck] = arr
        return arr

    def refresh(self, t: float, k: KernelState, cfg: Configuration, state_dep: bool,
                ap_valid: bool) -> None:
        """Inputs, normal forces, accelerations, constraint and holding torques at the kernel
        state's (t, X) for its modes, written into it (:func:`clutch_rig.physics.kernel.refresh`;
        the paper's Tint estimate from the previous accelerations if ``ap_valid``)."""
        p = self._plan
        pk, S, J, _ = self._model
        wv, um, stack = self._scratch
        kn.refresh(t, state_dep, self._paper, ap_valid, self._rows_x, wv, um, stack, k.fst,
                   k.ist, k.ctl, p.el_i, p.el_f, p.src_i, p.src_f, p.tab, p.prog_i, p.prog_f,
                   cfg.acc_x, cfg.acc_u, cfg.tint_x, cfg.tint_u, self.cfg_arrays(cfg)[0], pk, S,
                   J)

    def inputs(self, t: float, X: np.ndarray, modes: np.ndarray, dirs: np.ndarray,
               ctl: np.ndarray, state_dep: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """u(t, X), the normal forces and the holding torques (stuck: -1, see :meth:`holding`)
        for the given modes and directions, by the kernel's input evaluation."""
        p = self._plan
        nr = len(self._rows_x)
        wv = np.zeros(2 * nr)
        if state_dep:
            wv[0::2] = X[self._rows_x]  # the end-of-step entries (see InputPlan.rows)
        u, um = np.zeros(self._m), np.zeros(self._m)
        Fs, tst = np.zeros(self._ne), np.zeros(self._ne)
        kn.eval_inputs(t, t, wv, state_dep, False, modes, dirs, ctl, p.el_i, p.el_f, p.src_i,
                       p.src_f, p.tab, p.prog_i, p.prog_f, np.zeros(p.stack), u, um, Fs, tst)
        return u, Fs, tst

    def force(self, j: int, t: float) -> float:
        """Element ``j``'s normal force at time t (its profile or override)."""
        p = self._plan
        return float(kn.normal_force(p.el_i, p.el_f, p.prog_i, p.prog_f, p.tab, j, t,
                                     np.zeros(p.stack)))

    def holding(self, tint: np.ndarray, Fs: np.ndarray, tst: np.ndarray,
                cfg: Configuration) -> None:
        """The holding torques of the stuck elements into ``tst`` (in place)."""
        so = self.cfg_arrays(cfg)[0]
        kn.holding(np.ascontiguousarray(tint, dtype=float), len(so), Fs, tst, so,
                   self._plan.el_i, self._plan.el_f)

    def tint(self, X: np.ndarray, u: np.ndarray, alpha_prev: np.ndarray,
             cfg: Configuration) -> np.ndarray:
        """Constraint torques of the stuck elements (exact, or the paper's estimate)."""
        if not cfg.stuck_order:
            return np.zeros(0)
        if not self._paper:
            return cfg.tint_x.dot(X) + cfg.tint_u.dot(u)
        so = self.cfg_arrays(cfg)[0]
        out = np.empty(len(so))
        pk, S, J, _ = self._model
        kn.paper_tint(np.ascontiguousarray(X), np.ascontiguousarray(u),
                      np.ascontiguousarray(alpha_prev), len(so), so, pk, S, J, self._plan.el_i,
                      out)
        return out

    def joint(self, asm: Assembly, t: float, X: np.ndarray, modes: np.ndarray,
              dirs: np.ndarray, ctl: np.ndarray, names: Sequence[str], stuck: frozenset[int],
              alpha_prev: np.ndarray) -> Evaluation:
        """The physics of a trial lock configuration ``stuck`` at (t, X), the speeds projected
        onto it (momentum-conserving), for :func:`clutch_rig.physics.transitions.resolve`."""
        cfg = asm.configuration(frozenset(names[j] for j in stuck))
        p = self._plan
        pk, S, J, _ = self._model
        so = self.cfg_arrays(cfg)[0]
        tint, Fs, tst = np.zeros(len(so)), np.zeros(self._ne), np.zeros(self._ne)
        Xp, wv, u, um, stack = self._joint_scratch
        kn.joint(t, X, cfg.proj, cfg.dof > 0, self._rows_x, modes, dirs, ctl, p.el_i, p.el_f,
                 p.src_i, p.src_f, p.tab, p.prog_i, p.prog_f, self._paper, cfg.tint_x,
                 cfg.tint_u, so, pk, S, J, alpha_prev, Xp, wv, u, um, stack, tint, Fs, tst)
        return Evaluation(cfg.stuck_order, tint, Fs, tst)

    def event_gd(self, cfg: Configuration, kind: EventKind, j: int, d: float, X: np.ndarray,
                 u: np.ndarray, Fs: np.ndarray, tst: np.ndarray, a_prev: np.ndarray,
                 du: np.ndarray, dtst: float) -> tuple[float, float]:
        """Event function (negative before, >= 0 at / after the event) and its time derivative
        at a state of ``cfg`` (exact for a lock of an element sliding in direction ``d``;
        inputs taken linear over the step, as the integrator does, for a break-away)."""
        ia, ib = self._side[j]
        lock = kind == EventKind.LOCK
        pk, S, J, _ = self._model
        alpha, tint, out = self._gd_scratch
        c = np.ascontiguousarray
        kn.event_gd(lock, j, float(d), ia, ib, 0 if lock else cfg.stuck_order.index(j), c(X),
                    c(u), c(Fs), tst, c(a_prev), c(du), float(dtst), self._paper,
                    cfg.acc_x, cfg.acc_u, cfg.tint_x, cfg.tint_u, self.cfg_arrays(cfg)[0], pk,
                    S, J, self._plan.el_i, self._plan.el_f, alpha, tint, out)
        return float(out[0]), float(out[1])


class StepProbe:
    """A flagged step of size ``h`` from ``start`` = (t0, X0, u0, a0, F0, tst0): exact partial
    steps ``trial(tau)`` by the kernel's trial step ``step(X0, u0, t0, tau, Fz, Fp)`` on the
    step matrices ``full`` (tau = h) or ``partial(tau)``."""

    def __init__(self, h: float, start: tuple[float, np.ndarray, np.ndarray, np.ndarray,
                                               np.ndarray, np.ndarray],
                 full: tuple[np.ndarray, np.ndarray],
                 partial: Callable[[float], tuple[np.ndarray, np.ndarray]],
                 step: Callable[[np.ndarray, np.ndarray, float, float, np.ndarray, np.ndarray],
                                Trial]) -> None:
        self.h, self.start, self._full, self._partial, self._step = h, start, full, partial, step
        self._memo: dict[float, Trial] = {}

    def trial(self, tau: float) -> Trial:
        """The exact partial step to ``tau`` (memoised: the same tuple per tau)."""
        r = self._memo.get(tau)
        if r is None:
            Fz, Fp = self._full if tau == self.h else self._partial(tau)
            t0, X0, u0 = self.start[:3]
            r = self._step(X0, u0, t0, tau, Fz, Fp)
            self._memo[tau] = r
        return r

    def candidates(self, ev: Evaluator, cfg: Configuration,
                   cands: Sequence[tuple[EventKind, int]], dirs: np.ndarray, armed: np.ndarray,
                   force: Callable[[int, float], float]) -> list[Candidate]:
        """The flagged candidates of configuration ``cfg`` with their event functions over this
        step."""
        t0, X0, u0, a0, F0, tst0 = self.start
        h = self.h
        _, u1, _, tst1, _ = self.trial(h)
        du = (u1 - u0) / h
        out = []
        for kind, j in cands:
            if kind in (EventKind.OPEN, EventKind.CLOSE):
                out.append(Candidate(kind, j, force=_force_event(force, kind, j, t0)))
                continue
            dtst = (tst1[j] - tst0[j]) / h if kind == EventKind.BREAK_AWAY else 0.0
            d = float(dirs[j])

            def fg(tau: float, kind: EventKind = kind, j: int = j, dtst: float = dtst,
                   d: float = d) -> tuple[float, float]:
                if tau == 0.0:
                    return ev.event_gd(cfg, kind, j, d, X0, u0, F0.copy(), tst0.copy(), a0, du,
                                       dtst)
                X, u, Fs, tst, _ = self.trial(tau)
                return ev.event_gd(cfg, kind, j, d, X, u, Fs, tst.copy(), a0, du, dtst)

            out.append(Candidate(kind, j, fg=fg,
                                 disarmed=(kind == EventKind.LOCK and not armed[j])))
        return out


def _force_event(force: Callable[[int, float], float], kind: EventKind, j: int, t0: float
                 ) -> Callable[[float], float]:
    """OPEN: event once F <= 0; CLOSE: event once F > 0 (strictly)."""
    if kind == EventKind.OPEN:
        return lambda tau: -force(j, t0 + tau)

    def close(tau: float) -> float:
        F = force(j, t0 + tau)
        return F if F > 0.0 else F - 1e-30

    return close
