"""The ``step`` profile: ``before`` for t < time, ``after`` for t >= time, in the model
(:class:`clutch_rig.profiles.Step`), the kernel (``OP_STEP``) and the engine's CLOSE event.

Reference values: the step's definition itself (value ``after`` at t = time, issue 10 item 6);
the engine's grid is t = k dt as floats (``kernel.run``: ``t_next = (floor(t/dt) + 1) dt``), so a
step time on the grid closes the element at that grid point -- exactly T when T == k dt in
floating point (0.1 = 1000 * 1e-4 and 0.0375 = 150 * 2.5e-4 are, checked below), and otherwise
at the grid point, which for dt = 1e-4 is never below the decimal T and at most one ulp above it
(checked below). The comparison case -- a piecewise-linear step whose first row is the step,
times (T, T), values (0, F): clamped to its first value 0 at T, the CLOSE is located on
the force profile by the root finder within event_tol (1e-9 s) after T -- is the gap the issue
reports (it closed at 0.10000000076 s)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clutch_rig.engine import SolverOptions, simulate
from clutch_rig.errors import ConfigError
from clutch_rig.network import replace_friction
from clutch_rig.physics import kernel
from clutch_rig.physics.input_plan import _Builder
from clutch_rig.profiles import PiecewiseLinear, Step, Sum, profile_from_dict
from clutch_rig.state import EventKind
from clutch_rig.studies.fourdof import fourdof_network

F_APPLY = 6000.0  # N, Table 1 clamp force of the 4-DOF system (configs/fourdof.yaml)


def kernel_value(profile, t: float) -> float:
    """The kernel's value of ``profile`` at ``t`` (its post-order program)."""
    b = _Builder()
    start, ln = b.program(profile, "test")
    tab, prog_i, prog_f = b.arrays()
    return float(kernel.eval_program(prog_i, prog_f, tab, start, ln, t, np.zeros(b.depth)))


def _close_events(T: float, dt: float, profile) -> list:
    net = replace_friction(fourdof_network(), "clutch", normal_force=profile)
    res = simulate(net, T + 20 * dt, SolverOptions(dt=dt))
    return [e for e in res.events if e.kind is EventKind.CLOSE]


def test_step_values_in_model_and_kernel():
    T = 0.1
    p = profile_from_dict({"type": "step", "time": T, "before": -2.0, "after": F_APPLY})
    assert p == Step(T, -2.0, F_APPLY)
    below = math.nextafter(T, 0.0)
    for t, want in ((T, F_APPLY), (below, -2.0), (0.0, -2.0), (1.0, F_APPLY), (-1.0, -2.0)):
        assert p(t) == want
        assert kernel_value(p, t) == want
    # inside a sum (the stack path of the kernel) as well
    s = Sum((p, Step(0.2, 0.0, 1.0)))
    for t in [*np.linspace(0.0, 0.3, 301).tolist(), T, below, 0.2]:
        assert kernel_value(s, t) == s(t)


def test_the_gap_a_piecewise_step_at_its_first_row_is_zero_at_t():
    # the documented clamping of the one table (model/table.py: x <= xs[0] gives ys[0])
    p = PiecewiseLinear((0.1, 0.1), (0.0, F_APPLY))
    assert p(0.1) == 0.0 == kernel_value(p, 0.1)


@pytest.mark.parametrize(("T", "dt"), [(0.1, 1e-4), (0.0375, 2.5e-4)])
def test_step_on_a_grid_point_closes_exactly_at_t(T, dt):
    k = round(T / dt)
    assert k * dt == T  # T is the engine's grid point, bit for bit
    ev = _close_events(T, dt, Step(T, 0.0, F_APPLY))
    assert [(e.time, e.element) for e in ev] == [(T, "clutch")]


def test_decimal_step_time_closes_at_its_grid_point():
    # 0.1234 is not 1234 * 1e-4 in floats: the grid point is one ulp above it
    T, dt = 0.1234, 1e-4
    grid = 1234 * dt
    assert grid != T and grid == math.nextafter(T, math.inf)
    ev = _close_events(T, dt, Step(T, 0.0, F_APPLY))
    assert [(e.time, e.element) for e in ev] == [(grid, "clutch")]


def test_for_dt_1e4_the_grid_is_never_below_a_decimal_step_time():
    dt = 1e-4
    for k in range(1, 100001):
        T = round(k * dt, 4)
        assert k * dt >= T and (k * dt == T or k * dt == math.nextafter(T, math.inf))


def test_piecewise_step_at_its_first_row_closes_late_and_step_does_not():
    T, dt = 0.1, 1e-4
    late = _close_events(T, dt, PiecewiseLinear((T, T), (0.0, F_APPLY)))
    exact = _close_events(T, dt, Step(T, 0.0, F_APPLY))
    assert len(late) == 1 and T < late[0].time <= T + 1e-9  # event_tol of SolverOptions
    assert exact[0].time == T


def test_bad_step_specs_are_refused():
    with pytest.raises(ConfigError, match="needs 'after'"):
        profile_from_dict({"type": "step", "time": 0.1, "before": 0.0})
    with pytest.raises(ConfigError, match="did you mean 'after'"):
        profile_from_dict({"type": "step", "time": 0.1, "before": 0.0, "afterr": 1.0})
    with pytest.raises(ConfigError, match="expected a number"):
        profile_from_dict({"type": "step", "time": "soon", "before": 0.0, "after": 1.0})
