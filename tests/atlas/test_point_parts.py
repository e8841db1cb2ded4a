"""The parts of an atlas point made cheaper for the sweep (docs/atlas.md, "The last 20 %"): the
result assembly's one pass over the recorded rows, the per-process model cache of the atlas'
``build_shift(cache=True)``, and the metric helpers that replaced numpy one-liners.  Each is
checked against an independent computation of what it replaced."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from clutch_rig import metrics as mt
from clutch_rig.engine import Simulator, SolverOptions
from clutch_rig.physics import recording
from clutch_rig.powertrain import shift as sh
from clutch_rig.powertrain.config import at13_path
from clutch_rig.result import Deferred, SimulationResult
from clutch_rig.state import ClutchState
from clutch_rig.studies.fourdof import fig4_network


def _fourdof() -> Simulator:
    # Fig 4 at 88.5 Hz, mu_static 0.13 (paper section 2.3): stick-slip, so the lock
    # configurations alternate and one of them holds several separate runs of samples
    sim = Simulator(fig4_network(88.5, mu_static=0.13), SolverOptions(dt=2e-3))
    sim.advance(0.6)
    return sim


def _shift() -> Simulator:
    # the nominal 2-3 shift past the C1 lock-up (1.6 s, configs/at13.yaml), coarse dt for speed
    setup = sh.build_shift(sh.ShiftOptions(t_end=1.8, dt=5e-4, event_tol=1e-6))
    sim = Simulator(setup.network, setup.solver)
    sim.advance(setup.t_end)
    return sim


@pytest.mark.parametrize("make", [_fourdof, _shift], ids=["fourdof", "shift"])
def test_result_assembly_against_the_rows(make: object) -> None:
    """q, omega, the inputs and the modes are the recorded columns (the kernel's row layout:
    physics/recording.py); each sample's acceleration is acc_x X + acc_u u of the lock
    configuration of its own modes, computed here sample by sample (a mat-vec, so equal to
    rounding: rel 1e-12 of the row scale); the runs of equal modes are where the modes change."""
    sim = make()  # type: ignore[operator]
    res = sim.result(energy=False)
    rows = sim._k.rows()
    asm = sim.asm
    n, m, ne = asm.n, asm.m, len(res.element_names)
    o = 1 + 2 * n + 2 * m
    assert np.array_equal(res.t, rows[:, 0])
    assert np.array_equal(res.q, rows[:, 1:1 + n]) and np.array_equal(res.omega,
                                                                       rows[:, 1 + n:1 + 2 * n])
    assert np.array_equal(res.source_torque, rows[:, 1 + 2 * n:1 + 2 * n + asm.n_sources])
    assert np.array_equal(res.element_state, rows[:, o:o + ne].astype(np.int8))
    starts, codes = recording.mode_runs(res.element_state)
    change = np.flatnonzero((res.element_state[1:] != res.element_state[:-1]).any(axis=1)) + 1
    assert starts.tolist() == [0, *change.tolist()]
    assert len(set(codes.tolist())) < len(codes) or make is _shift  # a configuration recurs
    X, U = rows[:, 1:1 + 2 * n], rows[:, 1 + 2 * n:1 + 2 * n + m]
    for i in range(len(rows)):
        stuck = frozenset(nm for nm, md in zip(res.element_names, res.element_state[i],
                                               strict=True) if md == ClutchState.STUCK)
        cfg = asm.configuration(stuck)
        want = cfg.acc_x.dot(X[i]) + cfg.acc_u.dot(U[i])
        scale = np.abs(cfg.acc_x).dot(np.abs(X[i])) + np.abs(cfg.acc_u).dot(np.abs(U[i]))
        assert np.all(np.abs(res.alpha[i] - want) <= 1e-12 * scale + 1e-300), i
    # the energy terms not computed: NaN, and not writable (one array shared by the six)
    assert np.isnan(res.energy.kinetic).all() and not res.energy.kinetic.flags.writeable


@pytest.mark.parametrize("make", [_fourdof, _shift], ids=["fourdof", "shift"])
def test_mu_is_built_when_read(make: object, tmp_path: Path) -> None:
    """mu is not computed by the assembly (no metric reads it): the result holds a Deferred
    until mu is first read, then the array, kept.  Its values are each element's own friction
    law at |slip| (friction.py, the Python model: the kernel evaluates the same law, exactly --
    tests/physics/test_snapshot_take.py), and an override set after the result (a constant
    normal force) does not reach them; save / load round-trips it."""
    sim = make()  # type: ignore[operator]
    res = sim.result(energy=False)
    assert isinstance(res.mu_data, Deferred) and not res._built
    sim.set_override(res.element_names[0], 123.0)
    mu = res.mu
    assert res.mu is mu and mu.shape == res.slip.shape  # built once, kept
    for j, name in enumerate(res.element_names):
        law = sim.network.friction(name).friction
        want = np.array([law(abs(float(s))) for s in res.slip[:, j]])
        assert np.array_equal(mu[:, j], want), name
    back = SimulationResult.load(res.save(tmp_path / "r"))
    assert isinstance(back.mu_data, np.ndarray) and np.array_equal(back.mu, mu)


def test_build_shift_model_cache(tmp_path: Path) -> None:
    """build_shift(cache=True) gives the setup build_shift gives (the same network), shares the
    loaded model between equal keys, and keys on the overrides by type and repr and on the
    file's identity: an edited file is loaded again."""
    sh._MODELS.clear()
    o = sh.ShiftOptions(overrides={"C1_slope": 2.4e5})
    a = sh.build_shift(o, cache=True)
    assert a.network == sh.build_shift(o).network
    burst = sh.ShiftOptions(overrides={"C1_slope": 2.4e5}, pressure_burst=(200, 80, 0.95, 0.25))
    b = sh.build_shift(burst, cache=True)
    assert b.model.gearset is a.model.gearset  # the one loaded model, its own C1 profile
    assert b.network.friction("C1").normal_force != a.network.friction("C1").normal_force
    assert b.network == sh.build_shift(burst).network
    assert sh.build_shift(sh.ShiftOptions(overrides={"C1_slope": 2.5e5}), cache=True
                          ).model is not a.model
    neg = sh.ShiftOptions(friction="negative", overrides={"neg_slope": -0.0})
    pos_zero = sh.ShiftOptions(friction="negative", overrides={"neg_slope": 0.0})
    assert sh.build_shift(neg, cache=True).model is not sh.build_shift(pos_zero,
                                                                      cache=True).model
    cfg = tmp_path / "at13.yaml"
    shutil.copyfile(at13_path(), cfg)
    first = sh.build_shift(sh.ShiftOptions(config=str(cfg)), cache=True)
    assert sh.build_shift(sh.ShiftOptions(config=str(cfg)), cache=True).model is first.model
    text = cfg.read_text()
    assert "\n  r_w: 0.31" in text  # configs/at13.yaml's tyre radius, m
    cfg.write_text(text.replace("\n  r_w: 0.31", "\n  r_w: 0.32"))
    edited = sh.build_shift(sh.ShiftOptions(config=str(cfg)), cache=True)
    assert edited.model is not first.model and edited.model.params["r_w"] == 0.32
    assert len(sh._MODELS) <= sh._MODELS_MAX


def test_mean_columns_is_numpys_mean() -> None:
    """The wheels' mean without the stacked copy: numpy's mean over the stack is the row sum
    and one division by the count, so the same values bit for bit."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=(997, 5)) * np.array([1e-3, 1.0, 1e3, 7.0, 1e6])
    for cols in ([2], [0, 3], [1, 2], [0, 2, 4]):
        want = np.mean([a[:, c] for c in cols], axis=0)
        assert mt._mean_columns(a, cols).tobytes() == want.tobytes(), cols


def _dominant_frequency_by_mask(y: np.ndarray, h: float, fmin: float) -> float:
    """The definition as written before (docs/metrics.md section 6): the bins f >= fmin by a
    mask, the first largest of them, the log-parabola refinement."""
    w = np.hanning(y.size)
    nfft = int(2 ** math.ceil(math.log2(max(16 * y.size, 4096))))
    spec = np.abs(np.fft.rfft((y - np.mean(y)) * w, nfft))
    f = np.fft.rfftfreq(nfft, h)
    ok = np.nonzero(f >= fmin)[0]
    if ok.size < 3:
        return math.nan
    k = int(ok[np.argmax(spec[ok])])
    if 0 < k < spec.size - 1 and spec[k] > 0:
        a, b, c = (math.log(max(spec[i], 1e-300)) for i in (k - 1, k, k + 1))
        den = a - 2 * b + c
        return float(f[k] + (0.5 * (a - c) / den if den != 0 else 0.0) * (f[1] - f[0]))
    return float(f[k])


def test_dominant_frequency_tail_is_the_masked_bins() -> None:
    rng = np.random.default_rng(11)
    t = np.arange(3000) * 1e-4
    cases = [(np.sin(2 * np.pi * 37.0 * t) + 0.3 * np.sin(2 * np.pi * 0.5 * t), 1.0),
             (np.sin(2 * np.pi * 37.0 * t) + 0.3 * np.sin(2 * np.pi * 0.5 * t), 0.0),
             (rng.normal(size=t.size), 40.0), (np.zeros(t.size), 1.0),  # all bins equal
             (rng.normal(size=t.size), 4999.0), (rng.normal(size=t.size), 6000.0)]
    for y, fmin in cases:
        got, want = mt.dominant_frequency(y, 1e-4, fmin), _dominant_frequency_by_mask(y, 1e-4,
                                                                                      fmin)
        assert got == want or (math.isnan(got) and math.isnan(want)), (fmin, got, want)
    assert math.isnan(mt.dominant_frequency(rng.normal(size=t.size), 1e-4, 6000.0))
