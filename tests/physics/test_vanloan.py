"""The structured Van Loan exponential (clutch_rig.physics.expm.vanloan_expm), used by every
propagator, against the dense exponential of the same full matrix.

Reference values:

* the first 2r rows of ``expm(vanloan_matrix(A, B, h))`` (the dense compiled exponential, itself
  tested against ``scipy.linalg.expm`` in test_expm.py) and of ``scipy.linalg.expm``: the
  block-triangular identity of Van Loan 1978 ("Computing integrals involving the matrix
  exponential", IEEE TAC 23(3), Theorem 1) says the first block row of e^Z is
  [e^{A h}, G0, G1, G2] whatever the lower block rows are, so the structured result must equal
  those rows of the full exponential up to rounding;
* for the stiff 13-DOF shift an extended-precision reference (Taylor series of e^{Z 2^-s}, then s
  squarings, in numpy's long double: Moler and Van Loan, "Nineteen dubious ways to compute the
  exponential of a matrix, twenty-five years later", SIAM Review 45(1), 2003, methods 1 and 3;
  ``tests.physics.golden.conditioning.extended_expm``, which the golden conditioning uses too),
  because there the two double-precision algorithms differ by their own rounding;
* closed forms at h = 0 (e^Z of the nilpotent part alone: first block row [I, 0, 0, 0]).

Engine matrices: the Fig 4 network (free and locked), the full step and event-location partial
steps down to 1e-9 s; the nominal shift (free and initially stuck); random matrices at scales
spanning every Padé degree."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from clutch_rig.assembly import _expm_parts, assemble, propagator
from clutch_rig.physics.expm import expm, vanloan_expm, vanloan_matrix
from clutch_rig.powertrain.shift import ShiftOptions, build_shift
from clutch_rig.studies.fourdof import fig4_network
from tests.physics.golden.conditioning import extended_expm

# relative to max |entry| of the reference rows. 4-DOF: measured <= 1.5e-16 against expm and
# <= 4e-16 against scipy (a few ulps)
TOL = 1e-13
# against scipy (another scaling and squaring): test_expm.py's bound for the dense expm
SCIPY_TOL = 1e-12
# the stiff shift (||A h||_1 ~ 1e2 at h = 1e-4, strongly non-normal): measured against the
# extended-precision reference, structured 1.7e-12, dense expm 3.1e-12, scipy 1.4e-12 (h 1e-4,
# free); structured vs dense 1.8e-12 -- the difference of two double-precision evaluations of an
# ill-conditioned exponential, not of the block form
STIFF_REF_TOL = 5e-12
STIFF_TOL = 1e-11


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _rows(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    Z = vanloan_matrix(A, B, h)
    r2 = A.shape[0]
    return expm(Z)[:r2], sla.expm(Z)[:r2]


@pytest.mark.parametrize("locked", [False, True])
@pytest.mark.parametrize("h", [2e-3, 1e-3, 7.3e-4, 1e-5, 1e-9])
def test_fourdof_structured_equals_full_matrix_expm(locked: bool, h: float) -> None:
    net = fig4_network(35.6)
    asm = assemble(net)
    stuck = frozenset({net.frictions[0].name}) if locked else frozenset()
    A, B = _expm_parts(asm, asm.configuration(stuck))
    got = vanloan_expm(A, B, h)
    dense, scipy_rows = _rows(A, B, h)
    assert got.shape == dense.shape == (A.shape[0], A.shape[0] + 3 * B.shape[1])
    assert _rel(got, dense) < TOL
    assert _rel(got, scipy_rows) < TOL
    # Van Loan's first block: Phi = e^{A h}
    assert _rel(got[:, :A.shape[0]], sla.expm(A * h)) < TOL


@pytest.mark.skipif(np.finfo(np.longdouble).eps > 1e-18,
                    reason="long double is no wider than double on this platform")
@pytest.mark.parametrize("h", [1e-4, 3.7e-5, 1e-7])
def test_stiff_shift_structured_equals_full_matrix_expm(h: float) -> None:
    net = build_shift(ShiftOptions()).network
    asm = assemble(net)
    for stuck in (frozenset(), frozenset(net.initial.stuck)):
        A, B = _expm_parts(asm, asm.configuration(stuck))
        r2 = A.shape[0]
        Z = vanloan_matrix(A, B, h)
        got = vanloan_expm(A, B, h)
        ref = extended_expm(Z)[:r2]
        assert _rel(got, ref) < STIFF_REF_TOL, stuck
        assert _rel(got, expm(Z)[:r2]) < STIFF_TOL, stuck
        assert _rel(got, sla.expm(Z)[:r2]) < STIFF_TOL, stuck


def _degree_band(Z: np.ndarray) -> int:
    """The Padé degree the eta bounds of Al-Mohy and Higham 2009 (Algorithm 5.1) give (without
    the ell corrections), from the full matrix: to show the random cases below span them all."""
    def d(k: int) -> float:
        return float(np.linalg.norm(np.linalg.matrix_power(Z, k), 1)) ** (1.0 / k)
    eta1 = max(d(4), d(6))
    if eta1 <= 1.495585217958292e-2:
        return 3
    if eta1 <= 2.539398330063230e-1:
        return 5
    eta3 = max(d(6), d(8))
    if eta3 <= 9.504178996162932e-1:
        return 7
    if eta3 <= 2.097847961257068e0:
        return 9
    return 13


def test_random_matrices_every_pade_degree() -> None:
    rng = np.random.default_rng(11)
    bands = set()
    for scale in (1e-5, 1e-3, 3e-2, 0.2, 0.5, 1.5, 4.0, 50.0):
        for r2, n in ((2, 1), (6, 4), (10, 3)):
            A = rng.standard_normal((r2, r2))
            B = rng.standard_normal((r2, n))
            A *= scale / np.max(np.sum(np.abs(A), axis=0))
            B *= scale / np.max(np.sum(np.abs(B), axis=0))
            Z = vanloan_matrix(A, B, 1.0)
            bands.add(_degree_band(Z))
            got = vanloan_expm(A, B, 1.0)
            assert _rel(got, expm(Z)[:r2]) < TOL, (scale, r2, n)
            assert _rel(got, sla.expm(Z)[:r2]) < SCIPY_TOL, (scale, r2, n)
    assert bands == {3, 5, 7, 9, 13}


def test_h_zero_and_no_free_coordinate() -> None:
    net = fig4_network(35.6)
    asm = assemble(net)
    cfg = asm.configuration(frozenset())
    A, B = _expm_parts(asm, cfg)
    r2, n = B.shape
    # e^Z at h = 0: Z is the nilpotent block alone, whose exponential has the first block row
    # [I, 0, 0, 0] exactly
    want = np.zeros((r2, r2 + 3 * n))
    want[:, :r2] = np.eye(r2)
    assert np.array_equal(vanloan_expm(A, B, 0.0), want)
    # r = 0: no rows
    out = vanloan_expm(np.zeros((0, 0)), np.zeros((0, n)), 1e-3)
    assert out.shape == (0, 3 * n)
    # the propagator keeps its identity step for h = 0 (no exponential), as before
    assert propagator(asm, cfg, 0.0, cache=False).vanloan is None


def test_non_finite_input_gives_nan() -> None:
    A = np.eye(4)
    A[1, 2] = np.inf
    out = vanloan_expm(A, np.ones((4, 2)), 1e-3)
    assert out.shape == (4, 10) and np.all(np.isnan(out))
