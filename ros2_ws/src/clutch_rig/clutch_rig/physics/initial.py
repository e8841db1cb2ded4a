"""The initial state of a network: speeds, angles and, if asked, quasi-static shaft twists
(:func:`initial_state`), and the elements' initial modes (:func:`initial_modes`)."""

from __future__ import annotations

from collections.abc import Collection, Sequence

import numpy as np

from ..assembly import Assembly
from ..network import SpeedTable
from ..state import ClutchState

__all__ = ["initial_modes", "initial_state", "slips"]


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


def slips(side: Sequence[tuple[int, int]], w: np.ndarray) -> list[float]:
    """The slip omega_a - omega_b of every element (``side``: its coordinate indices, b = -1
    for ground)."""
    return [float(w[ia] - (w[ib] if ib >= 0 else 0.0)) for ia, ib in side]


def initial_modes(names: Sequence[str], stuck: Collection[str], slip: Sequence[float],
                  force: Sequence[float]) -> tuple[list[int], list[float]]:
    """Modes and sliding directions at t = 0: OPEN without normal force, STUCK if named in
    ``stuck``, else SLIPPING in the direction of its slip (+1 at zero slip; the direction of a
    non-sliding element is +1)."""
    modes, dirs = [], []
    for name, s, f in zip(names, slip, force, strict=True):
        if f <= 0.0:
            mode, d = ClutchState.OPEN, 1.0
        elif name in stuck:
            mode, d = ClutchState.STUCK, 1.0
        else:
            mode, d = ClutchState.SLIPPING, (1.0 if s >= 0 else -1.0)
        modes.append(int(mode))
        dirs.append(d)
    return modes, dirs
