"""Assembly of a :class:`~clutch_rig.network.Network` into matrices, and lock configurations.

Full coordinates are the inertia angles ``q`` (n) with speeds ``omega``; the equations are

    M alpha + C omega + K q = S u + W lambda,       W = [d_e (stuck elements) | G^T]

with ``u = [source torques..., friction-element torques...]`` (m inputs; column of a friction
element is ``d_e = e_b - e_a``, torque transmitted a -> b), ``G omega = 0`` the gear constraints and
``lambda`` the constraint torques (for a stuck element: its locked / shearing torque Tint).

A *configuration* is the frozenset of stuck element names.  Its admissible speeds are
``omega = T v`` with ``T`` an orthonormal basis of the null space of ``[G; d_e^T (stuck)]``, and
the reduced dynamics ``Mr v' + Cr v + Kr z = T^T (S u - K q_ref)`` with ``Mr = T^T M T`` etc.
For every configuration (cached) we precompute

* the exact accelerations ``alpha = acc_x @ [q; omega] + acc_u @ u``;
* the exact constraint torques of the stuck elements ``lambda = tint_x @ X + tint_u @ u``
  (the Lagrange multipliers, min-norm if the constraints are redundant);
* per step size ``h`` an exponential-integrator propagator on the full state ``X = [q; omega]``:
  ``X1 = P X0 + Q1 u0 + Q2 b + Q3 c`` for inputs ``u(s) = u0 + b s + c s^2`` over the step
  (s = tau / h; Van Loan block matrix exponential), exact for inputs quadratic in time -- the
  engine's quadratic hold through u0, u_mid, u1 is ``Rc @ [u0; u_mid; u1]``, its linear hold
  ``Q2 (u1 - u0)``. The exponential is the compiled one of :mod:`clutch_rig.physics.expm`.

Both are cached per process by content, not by object: an assembly carries a digest of its
matrices and names (``Assembly.digest``), a configuration is a pure function of that digest and its
stuck set, and a propagator of the configuration's key and ``h``. So a new :class:`Assembly` of an
equal network -- every Simulator of a sweep whose points differ only in friction or pressure
inputs, a repeated run -- reuses the configurations and the full-step propagators (matrix
exponentials) built before. Both caches are bounded LRUs (:data:`CONFIG_CACHE_SIZE`,
:data:`PROPAGATOR_CACHE_SIZE`); :func:`clear_caches` empties them (cold-cache benchmarks).
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import scipy.linalg as sla

from .errors import ConfigError
from .network import Network
from .physics.expm import vanloan_expm

__all__ = ["CONFIG_CACHE_SIZE", "PROPAGATOR_CACHE_SIZE", "Assembly", "Configuration",
           "Propagator", "assemble", "cache_info", "clear_caches", "propagator"]

#: configurations kept per process (LRU; a 13-DOF one is a few kB without its propagators)
CONFIG_CACHE_SIZE = 256
#: full-step propagators kept per process (LRU; ~20-40 kB each for the 13-DOF shift with the
#: engine's fused step matrices)
PROPAGATOR_CACHE_SIZE = 256


@dataclass(frozen=True)
class Propagator:
    """The exponential step of a configuration over ``h``.

    ``vanloan`` holds the first 2r rows [Phi, G0, G1, G2] of the reduced Van Loan exponential
    (None for r = 0 or h = 0): the engine's kernel steps from them in reduced coordinates
    (:mod:`clutch_rig.physics.stepmats`). The full-coordinate matrices P, Q1, Q2, Q3, Rc
    (X1 = P X0 + Q1 u0 + ... ) are formed from them when first read (tests, references)."""

    h: float
    vanloan: np.ndarray | None
    T: np.ndarray = field(repr=False)  # (n, r) of the configuration
    K: np.ndarray = field(repr=False)
    S: np.ndarray = field(repr=False)
    # derived data of users of the propagator (the engine's fused step matrices), built once
    aux: dict[object, object] = field(default_factory=dict, repr=False, compare=False)

    @cached_property
    def _full(self) -> tuple[np.ndarray, ...]:
        T, K, S = self.T, self.K, self.S
        n, r = T.shape
        m = S.shape[1]
        if self.vanloan is None:
            P = np.eye(2 * n)
            P[n:, n:] = T @ T.T  # h = 0: the speeds projected; r = 0: nothing moves
            z = np.zeros((2 * n, m))
            return P, z, z, z, np.zeros((2 * n, 3 * m))
        E = self.vanloan
        T2 = np.zeros((2 * n, 2 * r))
        T2[:n, :r] = T
        T2[n:, r:] = T
        G0, G1, G2 = (T2 @ E[:, 2 * r + k * n:2 * r + (k + 1) * n] for k in (0, 1, 2))
        P = np.hstack([-(G0 @ K), T2 @ E[:, r:2 * r] @ T.T])
        P[:n, :n] += np.eye(n)
        Q1, Q2, Q3 = G0 @ S, G1 @ S, G2 @ S
        # u(s) = u0 + b s + c s^2 with b = 4 um - 3 u0 - u1, c = 2 (u0 + u1) - 4 um
        Rc = np.hstack([-3.0 * Q2 + 2.0 * Q3, 4.0 * Q2 - 4.0 * Q3, -Q2 + 2.0 * Q3])
        return P, Q1, Q2, Q3, Rc

    @property
    def P(self) -> np.ndarray:  # noqa: N802 (2n, 2n)
        return self._full[0]

    @property
    def Q1(self) -> np.ndarray:  # noqa: N802 (2n, m)
        return self._full[1]

    @property
    def Q2(self) -> np.ndarray:  # noqa: N802 (2n, m) linear-in-time term
        return self._full[2]

    @property
    def Q3(self) -> np.ndarray:  # noqa: N802 (2n, m) quadratic-in-time term
        return self._full[3]

    @property
    def Rc(self) -> np.ndarray:  # noqa: N802
        """(2n, 3m) corrector of the quadratic hold: X1 = P X0 + Q1 u0 + Rc @ [u0; um; u1]."""
        return self._full[4]


@dataclass(frozen=True, eq=False)
class Configuration:
    stuck: frozenset[str]
    stuck_order: tuple[int, ...]  # element indices of the stuck elements, in lambda order
    T: np.ndarray  # (n, r) orthonormal basis of admissible speeds
    Mr: np.ndarray
    Cr: np.ndarray
    Kr: np.ndarray
    acc_x: np.ndarray  # (n, 2n)
    acc_u: np.ndarray  # (n, m)
    tint_x: np.ndarray  # (k, 2n)
    tint_u: np.ndarray  # (k, m)
    proj: np.ndarray  # (n, n) M-orthogonal projector onto range(T) (momentum-conserving lock)
    #: content key: the assembly digest and the stuck elements (the propagator cache's key)
    key: tuple[bytes, tuple[int, ...]] = (b"", ())
    _parts: dict[str, tuple[np.ndarray, ...]] = field(default_factory=dict, repr=False)

    @property
    def dof(self) -> int:
        return int(self.T.shape[1])


@dataclass(frozen=True, eq=False)
class Assembly:
    network: Network
    names: tuple[str, ...]
    J: np.ndarray  # (n,)
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    G: np.ndarray  # (n_gears, n)
    S: np.ndarray  # (n, m)
    D: np.ndarray  # (n, n_elements) element incidence d_e = e_b - e_a
    n_sources: int
    #: content digest of the names and matrices (equal networks, equal digests)
    digest: bytes = b""
    _configs: dict[frozenset[str], Configuration] = field(default_factory=dict, repr=False)

    @property
    def n(self) -> int:
        return len(self.names)

    @property
    def m(self) -> int:
        return int(self.S.shape[1])

    def element_index(self, name: str) -> int:
        return [e.name for e in self.network.frictions].index(name)

    def configuration(self, stuck: frozenset[str]) -> Configuration:
        """The (cached) reduced description of lock configuration ``stuck``."""
        cfg = self._configs.get(stuck)
        if cfg is None:
            key = (self.digest, stuck)
            cfg = _CONFIGS.get(key)
            if cfg is None:
                cfg = _build_configuration(self, stuck)
                _CONFIGS.put(key, cfg)
            self._configs[stuck] = cfg
        return cfg


class _LRU:
    """A bounded least-recently-used map (thread-safe; the sim node steps in its own thread)."""

    def __init__(self, size: int) -> None:
        self.size = size
        self._d: OrderedDict[object, object] = OrderedDict()
        self._lock = threading.Lock()
        self.hits = self.misses = 0

    def get(self, key: object) -> Any:
        with self._lock:
            v = self._d.get(key)
            if v is None:
                self.misses += 1
            else:
                self.hits += 1
                self._d.move_to_end(key)
            return v

    def put(self, key: object, value: object) -> None:
        with self._lock:
            self._d[key] = value
            self._d.move_to_end(key)
            while len(self._d) > self.size:
                self._d.popitem(last=False)

    def clear(self) -> None:
        with self._lock:
            self._d.clear()
            self.hits = self.misses = 0

    def __len__(self) -> int:
        return len(self._d)


_CONFIGS = _LRU(CONFIG_CACHE_SIZE)
_PROPAGATORS = _LRU(PROPAGATOR_CACHE_SIZE)


def clear_caches() -> None:
    """Empty the per-process configuration and propagator caches (the next Simulator of any
    network builds its configurations and matrix exponentials afresh: a cold-cache run)."""
    _CONFIGS.clear()
    _PROPAGATORS.clear()


def cache_info() -> dict[str, int]:
    """Sizes and hit / miss counts of the two caches (since the last :func:`clear_caches`)."""
    return {"configurations": len(_CONFIGS), "configuration_hits": _CONFIGS.hits,
            "configuration_misses": _CONFIGS.misses, "propagators": len(_PROPAGATORS),
            "propagator_hits": _PROPAGATORS.hits, "propagator_misses": _PROPAGATORS.misses}


def _digest(names: tuple[str, ...], elements: tuple[str, ...], n_sources: int,
            arrays: tuple[np.ndarray, ...]) -> bytes:
    """Content digest of an assembly: everything a configuration and its propagators are
    computed from (coordinate and element names, the source count, J, C, K, G, S, D)."""
    h = hashlib.blake2b(digest_size=20)
    h.update(repr((names, elements, n_sources)).encode())
    for a in arrays:
        h.update(repr(a.shape).encode())
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return h.digest()


def assemble(network: Network) -> Assembly:
    names = network.coordinate_names
    n = len(names)
    idx = {name: i for i, name in enumerate(names)}
    J = np.array([i.J for i in network.inertias], dtype=float)
    M = np.diag(J)
    C = np.zeros((n, n))
    K = np.zeros((n, n))
    for s in network.shafts:
        a = idx[s.a]
        b = None if s.b is None else idx[s.b]
        for mat, val in ((K, s.k), (C, s.c)):
            mat[a, a] += val
            if b is not None:
                mat[b, b] += val
                mat[a, b] -= val
                mat[b, a] -= val
    G = np.zeros((len(network.gears), n))
    for r, g in enumerate(network.gears):
        for node, coef in g.terms:
            G[r, idx[node]] += coef
    ne = len(network.frictions)
    D = np.zeros((n, ne))
    for j, e in enumerate(network.frictions):
        D[idx[e.a], j] -= 1.0
        if e.b is not None:
            D[idx[e.b], j] += 1.0
    ns = len(network.sources)
    S = np.zeros((n, ns + ne))
    for j, src in enumerate(network.sources):
        S[idx[src.node], j] = 1.0
    S[:, ns:] = D
    digest = _digest(tuple(names), tuple(e.name for e in network.frictions), ns,
                     (J, C, K, G, S, D))
    asm = Assembly(network, names, J, M, C, K, G, S, D, ns, digest)
    asm.configuration(frozenset())  # validates the free configuration
    return asm


def _build_configuration(asm: Assembly, stuck: frozenset[str]) -> Configuration:
    n, m = asm.n, asm.m
    order = tuple(sorted(asm.element_index(s) for s in stuck))
    rows = [asm.D[:, j] for j in order]
    Wc = np.column_stack(rows + [asm.G.T[:, i] for i in range(asm.G.shape[0])]) if (
        rows or asm.G.shape[0]) else np.zeros((n, 0))
    if Wc.shape[1]:
        # one SVD of Wc^T = u s vh gives both the null space (the rows of vh beyond the rank:
        # what scipy.linalg.null_space(Wc.T) returns, the same call and cut-off) and the
        # pseudo-inverse of Wc below (u[:, :rank] s^-1 vh[:rank]): ~60 us of the ~250 us of a
        # configuration's first build, which a cold shift pays at its first lock
        u, sv, vh = sla.svd(Wc.T, full_matrices=True)
        rank = int(np.sum(sv > np.amax(sv, initial=0.0) * np.finfo(float).eps * max(Wc.shape)))
        T = vh[rank:, :].T
    else:
        T = np.eye(n)
    r = T.shape[1]
    Mr = T.T @ asm.M @ T
    Cr = T.T @ asm.C @ T
    Kr = T.T @ asm.K @ T
    if r:
        ev = np.linalg.eigvalsh(Mr)
        if ev[0] <= 1e-12 * max(ev[-1], 1e-300):
            raise ConfigError(
                f"configuration stuck={sorted(stuck)}: a free coordinate has zero inertia "
                "(mass matrix of the admissible motions is singular)")
        Mr_inv = np.linalg.inv(Mr)
        Aq = T @ Mr_inv @ T.T  # alpha = Aq (S u - K q - C omega)
    else:
        Aq = np.zeros((n, n))
    acc_x = np.hstack([-Aq @ asm.K, -Aq @ asm.C])
    acc_u = Aq @ asm.S
    k = len(order)
    if k:
        # reaction R = M alpha - p = (M Aq - I) p, p = S u - K q - C omega; lambda = pinv(W) R
        Rm = asm.M @ Aq - np.eye(n)
        L = ((u[:, :rank] / sv[:rank]) @ vh[:rank, :])[:k] @ Rm  # pinv(Wc)[:k] @ Rm
        tint_x = np.hstack([-L @ asm.K, -L @ asm.C])
        tint_u = L @ asm.S
    else:
        tint_x = np.zeros((0, 2 * n))
        tint_u = np.zeros((0, m))
    proj = Aq @ asm.M if r else np.zeros((n, n))
    return Configuration(stuck, order, T, Mr, Cr, Kr, acc_x, acc_u, tint_x, tint_u, proj,
                         (asm.digest, order))


def _expm_parts(asm: Assembly, cfg: Configuration) -> tuple[np.ndarray, np.ndarray]:
    """Cached per configuration: the reduced system's state matrix ``A`` (2r x 2r) and input
    matrix ``B`` (2r x n, of the input n-vector p = S u - K q0) of the Van Loan matrix
    :func:`clutch_rig.physics.expm.vanloan_matrix` ``(A, B, h)``, [[A h, B h, 0, 0], [0, 0, I, 0],
    [0, 0, 0, 2 I], [0, 0, 0, 0]]."""
    parts = cfg._parts.get("vanloan")
    if parts is not None:
        return parts[0], parts[1]
    n, T = asm.n, cfg.T
    r = cfg.dof
    Mr_inv = np.linalg.inv(cfg.Mr)
    A = np.zeros((2 * r, 2 * r))
    A[:r, r:] = np.eye(r)
    A[r:, :r] = -Mr_inv @ cfg.Kr
    A[r:, r:] = -Mr_inv @ cfg.Cr
    B = np.zeros((2 * r, n))
    B[r:] = Mr_inv @ T.T
    parts = (A, B)
    cfg._parts["vanloan"] = parts
    return parts


def propagator(asm: Assembly, cfg: Configuration, h: float, cache: bool = True) -> Propagator:
    """Exponential-integrator propagator of ``cfg`` over a step ``h`` (with ``cache``: kept in
    the per-process LRU under the configuration's content key and h).

    With ``E = expm([[A h, B h, 0, 0], [0, 0, I, 0], [0, 0, 0, 2 I], [0, 0, 0, 0]])`` (A, B the
    reduced state and input matrices of the input n-vector p = S u - K q0) the first block row
    is [Phi, G0, G1, G2] with Phi = e^{A h} and Gk = int_0^h e^{A (h - tau)} B (tau / h)^k dtau,
    so that ``y(h) = Phi y0 + G0 p0 + G1 b + G2 c`` for p(tau) = p0 + b s + c s^2, s = tau / h
    (Van Loan); in full coordinates q = q0 + T z, omega = T v, z0 = 0, v0 = T^T omega0. The
    first block row is computed on its own, on the blocks
    (:func:`clutch_rig.physics.expm.vanloan_expm`).
    """
    key = (cfg.key, h)
    p: Propagator | None = _PROPAGATORS.get(key) if cache else None
    if p is not None:
        return p
    r = cfg.dof
    if r == 0 or h == 0.0:
        p = Propagator(h, None, cfg.T, asm.K, asm.S)
    else:
        A, B = _expm_parts(asm, cfg)
        p = Propagator(h, vanloan_expm(A, B, h), cfg.T, asm.K, asm.S)
    if cache:
        _PROPAGATORS.put(key, p)
    return p
