"""The divergence guard (clutch_rig.divergence) fed directly, and through the engine.

Reference values: IEEE 754 semantics (inf - inf = NaN, NaN compares False), and the closed form of
a free inertia under a constant torque, omega(t) = T t / J (Newton's second law)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clutch_rig.divergence import DEFAULT_SPEED_LIMIT, divergence
from clutch_rig.engine import Simulator, SolverOptions
from clutch_rig.errors import ConfigError, SolverDivergence
from clutch_rig.studies.fourdof import fourdof_network

OK_OMEGA = np.array([100.0, -250.0, 0.0])


def test_valid_state_passes():
    assert divergence(10.0, 1e9, OK_OMEGA) is None
    assert divergence(1e9, 1e9, OK_OMEGA) is None  # at the limit is still valid
    assert divergence(0.0, 1e9, np.zeros(0)) is None


@pytest.mark.parametrize("energy", [math.nan, math.inf, -math.nan])
def test_non_finite_energy_is_divergence(energy):
    # inf - inf inside K @ q gives NaN on one machine and inf on another: both must trip
    why = divergence(energy, 1e9, OK_OMEGA)
    assert why is not None
    assert ("NaN" in why) == math.isnan(energy)


def test_energy_above_limit_is_divergence():
    assert "above the limit" in str(divergence(2e9, 1e9, OK_OMEGA))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 3.3e200, -2 * DEFAULT_SPEED_LIMIT])
def test_exploding_state_is_divergence_even_with_finite_energy(bad):
    omega = OK_OMEGA.copy()
    omega[1] = bad
    why = divergence(1.0, 1e9, omega)
    assert why is not None and "angular velocity" in why


def test_speed_just_inside_the_bound_passes():
    assert divergence(1.0, 1e9, np.array([DEFAULT_SPEED_LIMIT])) is None


def test_options_refuse_bad_limits():
    with pytest.raises(ConfigError):
        SolverOptions(speed_limit=0.0)
    with pytest.raises(ConfigError):
        SolverOptions(speed_limit=math.nan)
    with pytest.raises(ConfigError):
        SolverOptions(energy_limit=-1.0)


def test_engine_reports_huge_torque_with_its_time():
    # T1 = 1e200 N m on J1 = 1 kg m^2 (Table 1): omega passes any bound within the first step, so
    # the first check (after 128 steps of 1e-3 s, or the end of the advance) reports it
    sim = Simulator(fourdof_network(), SolverOptions(dt=1e-3))
    sim.set_override("T1", 1e200)
    with pytest.raises(SolverDivergence, match=r"diverged at t=0\.128 s"):
        sim.advance(1.0)


def test_short_advance_is_checked_at_its_end():
    # fewer than 128 steps: the end-of-advance check still catches it
    sim = Simulator(fourdof_network(), SolverOptions(dt=1e-3))
    sim.set_override("T1", 1e200)
    with pytest.raises(SolverDivergence, match=r"t=0\.01 s"):
        sim.advance(0.01)


def test_speed_limit_is_configurable():
    # a free run of the Table 1 system under its nominal torque stays far below 1e5 rad/s but
    # exceeds a bound of 1 rad/s (it starts at the Table 1 initial speeds, > 1 rad/s)
    sim = Simulator(fourdof_network(), SolverOptions(dt=1e-3, speed_limit=1.0))
    with pytest.raises(SolverDivergence, match="beyond the bound"):
        sim.advance(0.01)
    Simulator(fourdof_network(), SolverOptions(dt=1e-3)).advance(0.01)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_step_is_refused_not_accepted(bad):
    """A step whose new state is not finite is refused by the kernel's acceptance (nothing of it
    accepted) and reported as a divergence at that step's time. The state is made non-finite
    here by writing one speed directly (IEEE 754: NaN and inf - inf propagate through the
    step's sums)."""
    sim = Simulator(fourdof_network(), SolverOptions(dt=1e-3))
    sim.advance(0.01)
    t, events = sim.t, sim.events
    k = sim._k
    k.X[k.X.size // 2 + 1] = bad
    k.state_written()
    with pytest.raises(SolverDivergence, match="non-finite state"):
        sim.advance(0.01)
    assert sim.t == t and sim.events == events
