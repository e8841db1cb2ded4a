"""The divergence guard of one simulator: the kernel's compiled test of a state, the reason
(:func:`clutch_rig.divergence.divergence`) worked out only for a state that fails it."""

from __future__ import annotations

import numpy as np

from ..assembly import Assembly
from ..divergence import divergence
from ..errors import SolverDivergence
from . import kernel as kn

__all__ = ["DivergenceGuard"]


class DivergenceGuard:
    """Stored energy and the divergence test of the states of one assembly (``fpar``: the
    kernel's parameters, holding the energy limit; ``J``, ``K`` the kernel's contiguous
    inertia and stiffness)."""

    def __init__(self, asm: Assembly, J: np.ndarray, K: np.ndarray, fpar: np.ndarray,
                 speed_limit: float) -> None:
        self._asm, self._J, self._K, self._fpar = asm, J, K, fpar
        self._speed_limit = speed_limit

    def energy(self, X: np.ndarray) -> float:
        """Stored energy 1/2 w'Jw + 1/2 q'Kq [J] (inf / NaN for a diverged state)."""
        n = self._asm.n
        q, w = X[:n], X[n:]
        with np.errstate(all="ignore"):
            return 0.5 * float(w @ (self._asm.J * w)) + 0.5 * float(q @ (self._asm.K @ q))

    def check(self, X: np.ndarray, t: float) -> None:
        """Raise :class:`SolverDivergence` (with its reason) when the state X at t diverged."""
        # the kernel's own compiled test first (~1 us; the numpy form cost ~40 us of every 1 ms
        # period in the sim node, which checks after each advance)
        if not kn.diverged(X, self._J, self._K, self._fpar):
            return
        why = divergence(self.energy(X), float(self._fpar[kn.P_ELIMIT]), X[self._asm.n:],
                         self._speed_limit)
        raise SolverDivergence(f"diverged at t={t:.9g} s: "
                               f"{why or 'energy or speed at its bound (kernel test)'}")
