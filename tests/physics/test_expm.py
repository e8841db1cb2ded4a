"""The compiled dense matrix exponential (clutch_rig.physics.expm.expm) against scipy.linalg.expm
(the engine's structured form, vanloan_expm, is tested in test_vanloan.py).

Reference values: ``scipy.linalg.expm`` (Al-Mohy and Higham 2009) for the engine's own Van Loan
matrices (Fig 4 network, free and locked configurations, the full step and event-location
partial steps down to 1e-9 s) and for random matrices spanning every Padé degree
(1-norms from 1e-3 to 50, so 3, 5, 7, 9 and 13 with scaling); closed forms for a rotation
generator (e^{[[0, -w], [w, 0]]} is the rotation by w) and a nilpotent Jordan block."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from clutch_rig.assembly import _expm_parts, assemble
from clutch_rig.physics.expm import expm, vanloan_matrix
from clutch_rig.powertrain.shift import ShiftOptions, build_shift
from clutch_rig.studies.fourdof import fig4_network

# relative to max |e^A|: a few hundred ulps (the two algorithms scale and square differently)
TOL = 1e-12
# the stiff 13-DOF shift (||A||_1 up to ~1e6): measured <= 3.1e-12 over every matrix of the
# nominal shift; choosing the scaling from ||A||_1 alone (Higham 2005) gave 1.5e-6 here
STIFF_TOL = 1e-10


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.mark.parametrize("locked", [False, True])
@pytest.mark.parametrize("h", [2e-3, 1e-3, 7.3e-4, 1e-5, 1e-9])
def test_engine_van_loan_matrices_match_scipy(locked: bool, h: float) -> None:
    net = fig4_network(35.6)
    asm = assemble(net)
    stuck = frozenset({net.frictions[0].name}) if locked else frozenset()
    A = vanloan_matrix(*_expm_parts(asm, asm.configuration(stuck)), h)
    assert _rel(expm(A), sla.expm(A)) < TOL


@pytest.mark.parametrize("h", [1e-4, 3.7e-5, 1e-7])
def test_stiff_shift_van_loan_matrices_match_scipy(h: float) -> None:
    net = build_shift(ShiftOptions()).network
    asm = assemble(net)
    for stuck in (frozenset(), frozenset(net.initial.stuck)):
        A = vanloan_matrix(*_expm_parts(asm, asm.configuration(stuck)), h)
        assert _rel(expm(A), sla.expm(A)) < STIFF_TOL


@pytest.mark.parametrize("norm", [1e-3, 0.1, 0.5, 1.5, 4.0, 50.0])
def test_random_matrices_every_pade_degree(norm: float) -> None:
    rng = np.random.default_rng(10)
    for _ in range(5):
        A = rng.standard_normal((12, 12))
        A *= norm / np.max(np.sum(np.abs(A), axis=0))
        assert _rel(expm(A), sla.expm(A)) < TOL


def test_closed_forms() -> None:
    w = 2.5
    R = expm(np.array([[0.0, -w], [w, 0.0]]))
    np.testing.assert_allclose(R, [[np.cos(w), -np.sin(w)], [np.sin(w), np.cos(w)]],
                               rtol=0, atol=1e-15)
    N = np.diag([1.0, 1.0, 1.0], k=1)  # e^N = I + N + N^2 / 2 + N^3 / 6 (N^4 = 0)
    N2 = N @ N
    np.testing.assert_allclose(expm(N), np.eye(4) + N + N2 / 2 + N2 @ N / 6, rtol=0,
                               atol=1e-15)


def test_non_finite_input_gives_nan() -> None:
    A = np.eye(3)
    A[1, 2] = np.inf
    assert np.all(np.isnan(expm(A)))
