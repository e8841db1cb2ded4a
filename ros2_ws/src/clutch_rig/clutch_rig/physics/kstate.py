"""The arrays one simulator hands the compiled kernel: state, work and recording buffers.

:class:`KernelState` allocates them in the layout of :func:`clutch_rig.physics.kernel.layout`
and names the slices the Python side reads and writes (``X``, ``u``, ``mode``, ...: views, never
rebound, written in place), so the engine never does offset arithmetic itself. It also owns the
recording buffer: rows are appended by the kernel (:func:`clutch_rig.physics.kernel.record`) and
read back as :meth:`rows`.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ClutchRigError
from ..state import ClutchState
from . import kernel as kn
from .input_plan import InputPlan

__all__ = ["KernelState", "grid_target"]


class KernelState:
    """State (``fst``, ``ist``), layout (``ctl``), parameters (``fpar``), work (``wk``) and
    recording (``rec``) arrays of one simulator."""

    def __init__(self, plan: InputPlan, n: int, m: int, ne: int, ns: int, *, quad: bool,
                 paper: bool, record: bool, arm_slip: float, speed_limit: float) -> None:
        self.n, self.m, self.ne = n, m, ne
        self.record_samples = record
        ctl = kn.layout(n, m, ne, ns, len(plan.rows), plan.stack)
        ctl[kn.C_OPEN], ctl[kn.C_SLIP], ctl[kn.C_STUCK] = (
            int(ClutchState.OPEN), int(ClutchState.SLIPPING), int(ClutchState.STUCK))
        ctl[kn.C_QUAD], ctl[kn.C_PAPER], ctl[kn.C_RECORD] = int(quad), int(paper), int(record)
        self.ctl = ctl
        self.fpar = np.zeros(kn.P_SIZE)
        self.fpar[kn.P_ARM] = arm_slip
        self.fpar[kn.P_SLIMIT] = speed_limit
        self.fst = np.zeros(int(ctl[kn.O_FST_END]))
        self.ist = np.zeros(int(ctl[kn.O_IST_END]), dtype=np.int64)
        self.wk = np.zeros(int(ctl[kn.O_WK_END]))
        self.out = np.zeros(3)
        f, i = self._fview, self._iview
        self.X, self.u = f(kn.O_X, 2 * n), f(kn.O_U, m)
        self.alpha, self.alpha_prev = f(kn.O_A, n), f(kn.O_AP, n)
        self.F, self.tst = f(kn.O_F, ne), f(kn.O_TST, ne)
        self.tint_vec, self.tint_el = f(kn.O_TV, ne), f(kn.O_TE, ne)
        self.dir = f(kn.O_DIR, ne)
        self.mode, self.armed, self.gmem_set = i(kn.O_MODE, ne), i(kn.O_ARM, ne), i(kn.O_GMH, ne)
        # X, u and alpha one after the other (the kernel's layout): one view of the three, so
        # that a snapshot copies them at once
        if not (ctl[kn.O_U] == ctl[kn.O_X] + 2 * n and ctl[kn.O_A] == ctl[kn.O_U] + m):
            raise ClutchRigError("kernel layout: X, u and alpha are not contiguous in fst")
        self.x_u_alpha = f(kn.O_X, 3 * n + m)
        self._plan = plan
        self.rec = np.empty((256, int(ctl[kn.C_REC_W])))
        self._kargs: tuple[np.ndarray, ...] = (np.empty(0),)
        #: T.T of the current configuration (set by the engine with ctl C_R)
        self.tt = np.zeros((0, -(-n // 8) * 8))

    def state_written(self) -> None:
        """Python wrote X (or used the kernel's work area for a trial): the kernel's next call
        takes its reduced state from X again (see physics.kernel)."""
        self.ist[self.ctl[kn.O_RV]] = 0

    def _fview(self, slot: int, size: int) -> np.ndarray:
        o = int(self.ctl[slot])
        return self.fst[o:o + size]

    def _iview(self, slot: int, size: int) -> np.ndarray:
        o = int(self.ctl[slot])
        return self.ist[o:o + size]

    def _wview(self, slot: int, size: int, off: int = 0) -> np.ndarray:
        o = int(self.ctl[slot]) + off
        return self.wk[o:o + size]

    @property
    def t(self) -> float:
        return float(self.fst[0])

    def clear(self) -> None:
        """All state zero and an empty recording."""
        self.fst[:] = 0.0
        self.ist[:] = 0
        self.rec = np.empty((256, self.rec.shape[1]))

    def kargs(self, model: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
        """The kernel's state, plan and model arrays (in its argument order after the
        configuration arrays), built once per recording buffer (the arrays are updated in
        place; the tuple saves its rebuilding per kernel call)."""
        ka = self._kargs
        if ka[-1] is not self.rec:
            p = self._plan
            pk, S, J, Kmat = model
            ka = (self.fst, self.ist, self.ctl, self.fpar, p.el_i, p.el_f, p.src_i, p.src_f,
                  p.tab, p.prog_i, p.prog_f, pk, S, J, Kmat, self.wk, self.rec)
            self._kargs = ka
        return ka

    @property
    def nrec(self) -> int:
        return int(self.ist[self.ctl[kn.O_NREC]])

    def rows(self) -> np.ndarray:
        """The recorded rows so far (a view)."""
        return self.rec[:self.nrec]

    def reserve(self, rows: int) -> None:
        """Room for ``rows`` more samples at once."""
        need = self.nrec + rows
        if need > self.rec.shape[0]:
            self.grow(need)

    def grow(self, rows: int = 0) -> None:
        """A recording buffer twice as long (at least ``rows``), the samples so far copied."""
        rec = self.rec
        new = np.empty((max(2 * rec.shape[0], rows), rec.shape[1]))
        r = self.nrec
        new[:r] = rec[:r]
        self.rec = new

    def ensure_room(self) -> None:
        if self.record_samples and self.nrec >= self.rec.shape[0]:
            self.grow()

    def record(self, um: np.ndarray, force: bool = False) -> None:
        """Append the current state as a sample with mid-step inputs ``um`` (when recording,
        or ``force``)."""
        if not (force or self.record_samples):
            return
        if self.nrec >= self.rec.shape[0]:
            self.grow()
        kn.record(self.fst, self.ist, self.ctl, um, self.rec)

    def count_step(self) -> int:
        """One more accepted step; the step count."""
        i = int(self.ctl[kn.O_NSTEP])
        self.ist[i] += 1
        return int(self.ist[i])

    def set_tint(self, tint: np.ndarray, stuck_order: tuple[int, ...]) -> None:
        """The constraint torques of the stuck elements (in constraint order and per element,
        NaN for the others)."""
        self.tint_vec[:len(tint)] = tint
        self.tint_el[:] = math.nan
        for q, j in enumerate(stuck_order):
            self.tint_el[j] = tint[q]

    def accept(self, t: float, X: np.ndarray, u: np.ndarray, Fs: np.ndarray, tst: np.ndarray,
               alpha: np.ndarray, tint: np.ndarray, a_prev: np.ndarray, um: np.ndarray,
               stuck_order: tuple[int, ...]) -> int:
        """A step computed in Python's event handling becomes the state (and a sample); the
        step count."""
        self.fst[0] = t
        self.X[:] = X
        self.state_written()
        self.u[:] = u
        self.F[:] = Fs
        self.tst[:] = tst
        self.alpha_prev[:] = a_prev
        self.alpha[:] = alpha
        self.set_tint(tint, stuck_order)
        self.record(um)
        return self.count_step()

    def work(self) -> tuple[np.ndarray, ...]:
        """Copies of the kernel's last trial: X1, u1, F, tst, u_mid, alpha1."""
        n2, m, ne = 2 * self.n, self.m, self.ne
        w = self._wview
        ya = int(self.ctl[kn.C_YA])
        return (w(kn.O_XF, n2).copy(), w(kn.O_U1, m).copy(), w(kn.O_F1, ne).copy(),
                w(kn.O_TST1, ne).copy(), w(kn.O_UM, m).copy(), w(kn.O_Y, self.n, ya).copy())

    def tint1(self, k: int) -> np.ndarray:
        """Copy of the kernel's step-end constraint torques (k stuck elements)."""
        return self._wview(kn.O_TI1, k).copy()

    def trial(self, X0: np.ndarray, u0: np.ndarray, t0: float, h: float, Fz: np.ndarray,
              Fp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The kernel's step from (t0, X0, u0) by h on the step matrices Fz, Fp, without
        acceptance, in the current modes: copies of X1, u1, F, tst, u_mid."""
        p = self._plan
        kn.trial(t0, h, X0, u0, Fz, Fp, self.tt, self.mode, self.dir, self.ctl, p.el_i, p.el_f,
                 p.src_i, p.src_f, p.tab, p.prog_i, p.prog_f, self.wk)
        self.state_written()
        X1, u1, Fs, tst, um, _ = self.work()
        return X1, u1, Fs, tst, um

    def candidates(self) -> list[tuple[int, int]]:
        """(kernel candidate code, element) of the flagged step."""
        wk = self.wk
        o = int(self.ctl[kn.O_CAND])
        return [(int(wk[o + 1 + 2 * c]), int(wk[o + 2 + 2 * c])) for c in range(int(wk[o]))]


def grid_target(t: float, duration: float, dt: float) -> tuple[float, float, float]:
    """(t_target, eps, t_stop) of an advance by ``duration`` from ``t`` on the grid i * dt.

    A target that is a grid point up to rounding lands exactly on it. Without this, many short
    calls (the real-time node advances by one step at a time) accumulate rounding in t, fall off
    the grid by more than eps after ~1e5 calls and then take a sliver step plus an off-size step
    per call, each needing a fresh matrix exponential (10x slower)."""
    t_target = t + duration
    grid = round(t_target / dt) * dt
    if abs(t_target - grid) <= 1e-9 * dt:
        t_target = grid
    eps = 1e-12 * max(1.0, abs(t_target))
    return t_target, eps, t_target - eps
