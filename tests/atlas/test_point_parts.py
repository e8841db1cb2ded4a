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
from clutch_rig.powertrain.config import FrictionCurve, at13_path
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
    rows = sim.recorded_rows()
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
def test_acceleration_columns_do_not_depend_on_the_others(make: object) -> None:
    """recording.accelerations sums in a fixed order (physics/recording.py ``_acc_run``): a
    column asked for alone, or with others in another order, and the samples taken from another
    first row (so that they fall differently into its groups of four) give the full result's
    values bit for bit -- what lets the atlas's trace compute only the columns its metrics read
    (atlas/trace.py) and still equal the result's trace."""
    sim = make()  # type: ignore[operator]
    res = sim.result(energy=False)
    rows = sim.recorded_rows()
    asm = sim.asm
    n, m = asm.n, asm.m
    X = np.ascontiguousarray(rows[:, 1:1 + 2 * n])
    U = np.ascontiguousarray(rows[:, 1 + 2 * n:1 + 2 * n + m])
    names = res.element_names
    code = np.rint(res.element_state).astype(np.int64) @ (4 ** np.arange(len(names)))
    full = recording.accelerations(asm, names, X, U, code)
    assert np.array_equal(full, res.alpha)
    last = n - 1
    for cols in ([last], [last, 0], [2, 1, 0]):
        assert np.array_equal(recording.accelerations(asm, names, X, U, code, cols),
                              full[:, cols])
    for first in (1, 2, 3, 5):
        part = recording.accelerations(asm, names, X[first:], U[first:], code[first:], [last])
        assert np.array_equal(part[:, 0], full[first:, last])
    for bad in ([n], [-1], [0, n + 3]):  # refused, never read out of bounds (compiled code)
        with pytest.raises(ValueError, match="coordinate indices"):
            recording.accelerations(asm, names, X, U, code, bad)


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


@pytest.mark.parametrize(("overrides", "friction", "damping"), [
    ({"C1_slope": 2.4e5}, "positive", True),             # the bench's axis
    ({"C1_t_ramp": 1.58}, "negative", True),             # ramp_at (Fig 19)
    ({"C1_slope": 2.6e5, "C1_t_ramp": 1.4}, "positive", False),
    ({"C1_p_line": 1.0e6, "B1_t_off": 0.9}, "positive", True),  # both profiles
    ({"C1_slope": -0.0}, "positive", True),
])
def test_model_with_profile_overrides_is_the_load(overrides: dict[str, float],
                                                  friction: FrictionCurve, damping: bool) -> None:
    """A model derived from a load with other overrides when only pressure-profile parameters
    change (configs/at13.yaml: C1_slope, C1_t_ramp, C1_p_line are read only by C1's pressure,
    B1_t_off only by B1's) is the load of those overrides: equal networks (every element,
    profile, parameter and the initial state) and parameters in the same order."""
    from clutch_rig.powertrain.config import load_at13, with_profile_overrides

    near = load_at13(friction=friction, damping=damping, overrides={"C1_slope": 2.5e5})
    got = with_profile_overrides(near, None, damping, overrides)
    want = load_at13(friction=friction, damping=damping, overrides=overrides)
    assert got is not None
    assert got.network == want.network
    assert list(got.params.items()) == list(want.params.items())
    assert got.converter is near.converter and got.friction == friction


@pytest.mark.parametrize("overrides", [
    {"neg_slope": -5e-5},    # the negative friction curve (friction_curves)
    {"A_C1": 0.01},          # C1's piston area: the element, not its pressure profile
    {"J12": 100.0},          # read by load_at13 itself (the vehicle)
    {"r_w": 0.32},           # read by load_at13 itself (the vehicle)
    {"omega_turbine_0": 200.0},  # read by load_at13 itself (the initial gear speeds)
    {"no_such_parameter": 1.0},  # refused by the load, with its message
])
def test_model_with_other_overrides_is_loaded(overrides: dict[str, float]) -> None:
    """Any changed parameter read outside the pressure profiles: no derived model (the caller
    loads), and through build_shift(cache=True) the same network as a load."""
    from clutch_rig.errors import ConfigError
    from clutch_rig.powertrain.config import load_at13, with_profile_overrides

    near = load_at13(friction="negative")
    assert with_profile_overrides(near, None, True, overrides) is None
    sh._MODELS.clear()
    sh.build_shift(sh.ShiftOptions(friction="negative"), cache=True)
    o = sh.ShiftOptions(friction="negative", overrides=overrides)
    if "no_such_parameter" in overrides:
        with pytest.raises(ConfigError, match="unknown parameter 'no_such_parameter'"):
            sh.build_shift(o, cache=True)
        return
    assert sh.build_shift(o, cache=True).network == sh.build_shift(o).network


def test_build_shift_cache_derives_profile_changes() -> None:
    """build_shift(cache=True) of a point that changes only C1_slope is derived from the last
    model of the same file, curve and damping (shares its converter and parsed data) and gives
    the network build_shift gives."""
    sh._MODELS.clear()
    a = sh.build_shift(sh.ShiftOptions(overrides={"C1_slope": 2.4e5}), cache=True)
    o = sh.ShiftOptions(overrides={"C1_slope": 2.45e5}, pressure_oscillation=(2.5, 80.0))
    b = sh.build_shift(o, cache=True)
    assert b.model is not a.model and b.model.data is a.model.data
    assert b.network == sh.build_shift(o).network
    other_curve = sh.build_shift(sh.ShiftOptions(friction="negative",
                                                 overrides={"C1_slope": 2.45e5}), cache=True)
    assert other_curve.model.data is not a.model.data  # another curve: loaded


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


def _same_bits(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return (a.dtype == b.dtype and a.shape == b.shape
            and np.ascontiguousarray(a).tobytes() == np.ascontiguousarray(b).tobytes())


def _stick_slip_shift() -> Simulator:
    # the negative C1 curve with a 2.5 % / 80 Hz pressure oscillation and the paper's Tint
    # (configs/at13.yaml; docs/atlas.md map 2): C1 locks and breaks away repeatedly, so the lock
    # configurations recur and the element arrays switch between their three formulas
    setup = sh.build_shift(sh.ShiftOptions(friction="negative", pressure_oscillation=(2.5, 80.0),
                                           tint_method="paper", t_end=1.6, dt=5e-4,
                                           event_tol=1e-6))
    sim = Simulator(setup.network, setup.solver)
    sim.advance(setup.t_end)
    return sim


@pytest.mark.parametrize("make, roles", [(_fourdof, mt.FOURDOF_ROLES), (_shift, mt.AT13_ROLES),
                                         (_stick_slip_shift, mt.AT13_ROLES)],
                         ids=["fourdof", "shift", "stick-slip shift"])
def test_recorded_trace_is_the_results_trace(make: object, roles: mt.Roles) -> None:
    """The atlas worker's trace from the recorded rows (atlas/trace.py) is taken for the
    engine's rows (not None: the layout it reads is the recording's) and is, array by array and
    bit for bit, the trace of the result the CLI builds (trace_from_result of
    Simulator.result(), the reference), with the same events, roles and area; the metrics of
    the two are then the same too.  It holds the oncoming element's samples only (no metric
    reads the off-going element's: its events, which are there, and its name)."""
    from clutch_rig.atlas.trace import recorded_trace

    sim = make()  # type: ignore[operator]
    want = mt.trace_from_result(sim.result(), roles, 0.0123, only_roles=True)
    got = recorded_trace(sim, roles, 0.0123)
    assert got is not None, "the recorded rows are not in the layout atlas/trace.py reads"
    for k in ("t", "output_torque", "vehicle_accel", "hub_accel"):
        assert _same_bits(getattr(got, k), getattr(want, k)), k
    assert list(got.elements) == [roles.oncoming]
    el = want.elements[roles.oncoming]
    for k in ("t", "state", "slip", "torque", "tst", "tint"):
        assert _same_bits(getattr(got.elements[roles.oncoming], k), getattr(el, k)), k
    assert (got.events, got.oncoming, got.offgoing, got.friction_area) == (
        want.events, want.oncoming, want.offgoing, want.friction_area)
    assert len(got.events) >= 2 and (make is _shift or (want.elements[roles.oncoming].state
                                                         == ClutchState.STUCK).any())
    o = mt.MetricOptions(forcing_hz=80.0)
    assert repr(mt.shift_metrics(got, o)) == repr(mt.shift_metrics(want, o))


def test_recorded_trace_of_other_rows_is_none_and_the_worker_falls_back() -> None:
    """Rows not in the layout the atlas trace reads (another width) give None; the worker's
    trace (runner._trace) is then the result's, the same values."""
    from clutch_rig.atlas.runner import _trace
    from clutch_rig.atlas.trace import recorded_trace

    sim = _fourdof()

    class OtherRows:
        """A simulator whose rows have one column more than the recording's layout."""

        asm = sim.asm
        events = sim.events
        result = sim.result

        @staticmethod
        def recorded_rows() -> np.ndarray:
            r = sim.recorded_rows()
            return np.hstack([r, np.zeros((len(r), 1))])

    assert recorded_trace(OtherRows(), mt.FOURDOF_ROLES, None) is None
    fb = _trace(OtherRows(), mt.FOURDOF_ROLES, None)
    ref = mt.trace_from_result(sim.result(energy=False), mt.FOURDOF_ROLES, None, True)
    assert _same_bits(fb.output_torque, ref.output_torque) and fb.events == ref.events
    assert repr(mt.shift_metrics(fb)) == repr(mt.shift_metrics(ref))


def test_points_leave_the_base_unchanged() -> None:
    """point_config copies only the top level of the base (atlas/point.py): an axis over a
    block's key gives each point its own block, and the spec's base is never changed."""
    import copy
    import json

    from clutch_rig.atlas.spec import parse_spec

    spec = parse_spec({"model": "shift", "base": {
        "pressure_burst": {"kpa": 200, "frequency_hz": 80, "t0": 0.95, "duration": 0.25},
        "set": {"neg_slope": -1e-4}}, "axes": [
        {"param": "pressure_burst.kpa", "values": [100.0, 300.0]},
        {"param": "set.C1_slope", "values": [2.4e5, 2.6e5]}]})
    before = copy.deepcopy(spec.base)
    pts = spec.points()
    assert spec.base == before
    cfgs = [json.loads(p.config) for p in pts]
    assert [c["options"]["pressure_burst"]["kpa"] for c in cfgs] == [100.0, 100.0, 300.0, 300.0]
    assert [c["set"] for c in cfgs] == [{"neg_slope": -1e-4, "C1_slope": v}
                                        for v in (2.4e5, 2.6e5, 2.4e5, 2.6e5)]
    assert all(c["options"]["pressure_burst"]["t0"] == 0.95 for c in cfgs)
    assert spec.points() == pts  # the same configurations and hashes again


def test_journal_line_is_in_the_file_at_once(tmp_path: Path) -> None:
    """Every appended row is flushed to the journal before append returns (another reader sees
    it: a killed sweep keeps it), fsynced or not (atlas/table.py, FSYNC_INTERVAL)."""
    from clutch_rig.atlas.spec import parse_spec
    from clutch_rig.atlas.table import PARTS, AtlasTable, part_rows
    from clutch_rig.metrics import METRIC_NAMES

    spec = parse_spec({"model": "fourdof", "base": {"t_end": 0.2, "dt": 1e-3},
                       "axes": [{"param": "set.mu_static", "values": [0.13, 0.14, 0.15]}]})
    pts = spec.points()
    table = AtlasTable(tmp_path, spec)
    for k, p in enumerate(pts):
        table.append(p, {"metrics": dict.fromkeys(METRIC_NAMES, 0.5), "status": "ok",
                         "error": None, "wall_time": 1.0, "config": p.config, "events": []})
        assert part_rows(tmp_path) == k + 1  # within one FSYNC_INTERVAL: not all fsynced
    assert set(AtlasTable(tmp_path, spec).existing()) == {p.hash for p in pts}
    table.close()
    assert len(next((tmp_path / PARTS).glob("rows-*.jsonl")).read_text().splitlines()) == 3
