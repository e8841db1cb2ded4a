"""Linear stability and modal analysis about sliding (Crowther et al. 2004, section 2.1).

Linearising the sliding friction torque ``T = sgn(s) cap(mu(|s|), F)`` about a slip state gives
a viscous coupling ``g = dT/ds = mu'(|s|) * dcap/dmu`` between the element's two sides -- for a
clutch ``g = mu' Ns Rm F`` (paper eqs 11-16) -- added to the damping matrix as ``g d_e d_e^T``.
In the reduced coordinates of a lock configuration (``omega = T v``; gear constraints and stuck
elements removed) the state matrix is

    A = [[0, I], [-Mr^-1 Kr, -Mr^-1 Cr]],   Mr = T^T M T, Cr = T^T (C + sum g d d^T) T, Kr = T^T K T

whose eigenvalues give frequencies, real parts (growth / decay rates, 1/s) and damping ratios;
mode shapes are mapped back to named coordinates and reported with kinetic-energy shares
``J_i |phi_i|^2 / sum_j J_j |phi_j|^2`` (phi the speed part of the eigenvector).

Table 2 of the paper, explained
-------------------------------
Table 1 as printed (F = 6000 N, Rm = 0.057477 m, Ns = 10) gives ``g = 1e-4 * 10 * Rm * 6000 =
0.3449 Nms/rad`` for mu' = 1e-4 and eigenvalues ``-1.1493 +- 555.8i`` (88.47 Hz) and
``-1.6691 +- 223.6i`` (35.59 Hz), plus the rigid-body pair 0 and ``-g (1/(J1+J2) + 1/(J3+J4))``.
The paper prints -0.192 / -0.278 with "imaginary parts" +-5.559 / +-2.236.  Both columns are
reproduced exactly by two separate facts:

* the imaginary parts are in units of 100 rad/s (555.9 / 100 = 5.559, 223.6 / 100 = 2.236); the
  frequency column (88.5, 35.6 Hz = imag / 2 pi) agrees with the unscaled values;
* the real parts are *not* on that scale (they would be -0.0115 / -0.0167); they are what the
  same formula gives with F = 1000 N instead of 6000 N (g = 0.05748 Nms/rad: -0.1916 and
  -0.2782; the real parts are linear in F for small g).  The ratio computed/printed is 6.00 for
  both modes, so the paper's stability run used F = 1000 N (or, equivalently, mu' = 1.67e-5);
  the frequencies do not depend on F.  ``clutch-rig stability fourdof --friction-slope 1e-4
  --set F=1000 --json`` reproduces the printed real parts.

We do not change Table 1: the tests assert the Table 1 values and record the printed ones.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .assembly import assemble
from .friction import friction_slope
from .network import Network

__all__ = [
    "LinearModel",
    "ModalAnalysis",
    "Mode",
    "coupling_damping",
    "linearize",
    "modal_analysis",
]


@dataclass(frozen=True)
class LinearModel:
    coordinate_names: tuple[str, ...]
    stuck: frozenset[str]
    T: np.ndarray  # (n, r) reduced basis
    M: np.ndarray  # reduced (r, r)
    C: np.ndarray
    K: np.ndarray
    A: np.ndarray  # (2r, 2r)
    J: np.ndarray  # full inertias (n,)
    g: Mapping[str, float]  # friction coupling per sliding element (Nms/rad)


@dataclass(frozen=True)
class Mode:
    eigenvalue: complex
    frequency_hz: float  # |imag| / 2 pi
    real: float  # 1/s
    imag: float  # rad/s
    damping_ratio: float  # -real / |lambda| (0 for lambda == 0)
    shape: tuple[complex, ...]  # speed part in full coordinates, max-normalised
    shares: Mapping[str, float]  # kinetic-energy share per coordinate

    @property
    def unstable(self) -> bool:
        return self.real > 1e-9 * max(1.0, abs(self.eigenvalue))

    def to_dict(self) -> dict[str, object]:
        return {"real": self.real, "imag": self.imag, "frequency_hz": self.frequency_hz,
                "damping_ratio": self.damping_ratio, "shares": dict(self.shares)}


@dataclass(frozen=True)
class ModalAnalysis:
    model: LinearModel
    modes: tuple[Mode, ...]  # all 2r eigenvalues, sorted by frequency then real part

    @property
    def eigenvalues(self) -> np.ndarray:
        return np.array([m.eigenvalue for m in self.modes])

    def oscillatory(self) -> tuple[Mode, ...]:
        """One mode per complex-conjugate pair (imag > 0)."""
        return tuple(m for m in self.modes if m.imag > 1e-9)

    def nearest(self, frequency_hz: float) -> Mode:
        return min(self.oscillatory(), key=lambda m: abs(m.frequency_hz - frequency_hz))


def coupling_damping(network: Network, slip: Mapping[str, float] | None = None,
                     normal_force: Mapping[str, float] | None = None, t: float = 0.0,
                     stuck: frozenset[str] = frozenset()) -> dict[str, float]:
    """g = dT/ds of every sliding element (paper: g = mu' Ns Rm F for a clutch)."""
    slip = slip or {}
    normal_force = normal_force or {}
    out = {}
    for e in network.frictions:
        if e.name in stuck:
            continue
        F = normal_force.get(e.name, e.force(t))
        if F <= 0:
            continue
        s = slip.get(e.name, 1.0)
        d = 1.0 if s >= 0 else -1.0
        mu = e.friction(abs(s))
        out[e.name] = friction_slope(e.friction, abs(s)) * e.geometry.dcapacity_dmu(mu, F, d)
    return out


def linearize(network: Network, stuck: frozenset[str] | set[str] = frozenset(),
              slip: Mapping[str, float] | None = None,
              normal_force: Mapping[str, float] | None = None, t: float = 0.0,
              include_damping: bool = True) -> LinearModel:
    """Linear model about sliding in lock configuration ``stuck`` (any network, gears ok).

    ``slip`` (rad/s, signed) sets the operating point of each sliding element's friction curve
    (default 1 rad/s), ``normal_force`` its force (default: its profile at ``t``)."""
    stuck = frozenset(stuck)
    asm = assemble(network)
    cfg = asm.configuration(stuck)
    g = coupling_damping(network, slip, normal_force, t, stuck)
    C = asm.C.copy() if include_damping else np.zeros_like(asm.C)
    for name, gv in g.items():
        d = asm.D[:, asm.element_index(name)]
        C += gv * np.outer(d, d)
    T = cfg.T
    r = T.shape[1]
    Mr, Kr, Cr = cfg.Mr, cfg.Kr, T.T @ C @ T
    Minv = np.linalg.inv(Mr) if r else np.zeros((0, 0))
    A = np.zeros((2 * r, 2 * r))
    A[:r, r:] = np.eye(r)
    A[r:, :r] = -Minv @ Kr
    A[r:, r:] = -Minv @ Cr
    return LinearModel(asm.names, stuck, T, Mr, Cr, Kr, A, asm.J, g)


def modal_analysis(network: Network, stuck: frozenset[str] | set[str] = frozenset(),
                   slip: Mapping[str, float] | None = None,
                   normal_force: Mapping[str, float] | None = None, t: float = 0.0,
                   include_damping: bool = True) -> ModalAnalysis:
    """Eigenvalues, frequencies, real parts, damping ratios, shapes and energy shares."""
    lm = linearize(network, stuck, slip, normal_force, t, include_damping)
    r = lm.T.shape[1]
    vals, vecs = np.linalg.eig(lm.A)
    # clean round-off: the rigid-body zeros form Jordan blocks, split by ~sqrt(eps) * |A|
    scale = max(1.0, float(np.max(np.abs(vals)))) if vals.size else 1.0
    modes = []
    for i, lam in enumerate(vals):
        lam_c = complex(lam)
        re = 0.0 if abs(lam_c.real) < 1e-7 * scale else lam_c.real
        im = 0.0 if abs(lam_c.imag) < 1e-7 * scale else lam_c.imag
        lam_c = complex(re, im)
        v = vecs[r:, i] if abs(lam_c) > 0 else vecs[:r, i]
        phi = lm.T @ v
        ke = lm.J * np.abs(phi) ** 2
        tot = float(ke.sum())
        shares = {name: (float(x) / tot if tot > 0 else 0.0)
                  for name, x in zip(lm.coordinate_names, ke, strict=True)}
        k = int(np.argmax(np.abs(phi))) if phi.size else 0
        shape = tuple(complex(x) for x in (phi / phi[k] if phi.size and phi[k] != 0 else phi))
        mag = abs(lam_c)
        modes.append(Mode(lam_c, abs(im) / (2 * math.pi), re, im,
                          (-re / mag) if mag > 0 else 0.0, shape, shares))
    modes.sort(key=lambda m: (round(m.frequency_hz, 9), m.real, m.imag))
    return ModalAnalysis(lm, tuple(modes))
