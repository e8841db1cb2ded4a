"""The one table type (clutch_rig.model.table.Table) and the kernel's lookup over its rows.

Reference values: the model classes' own lookups (PiecewiseLinear, TabulatedMu, SpeedTable, each
written before the table type existed) -- the table and the kernel must give the same numbers,
bit for bit, at every breakpoint, inside every interval, outside the range and at steps."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from clutch_rig.errors import ConfigError
from clutch_rig.friction import TabulatedMu
from clutch_rig.model.table import Table
from clutch_rig.network import SpeedTable
from clutch_rig.physics import kernel
from clutch_rig.physics.input_plan import _Builder
from clutch_rig.profiles import PiecewiseLinear


def _probe(xs: tuple[float, ...]) -> list[float]:
    lo, hi = xs[0] - 1.0, xs[-1] + 1.0
    mids = [0.5 * (a + b) for a, b in itertools.pairwise(xs)]
    return [*np.linspace(lo, hi, 97).tolist(), *xs, *mids]


def _kernel(xs: tuple[float, ...], ys: tuple[float, ...], steps: bool):
    b = _Builder()
    off, ln = b.table(Table(xs, ys, strictly_increasing=not steps))
    tab, _, _ = b.arrays()
    return lambda x: kernel.lookup(tab, off, ln, x)


@pytest.mark.parametrize("seed", range(40))
def test_table_and_kernel_equal_the_model_lookups(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 25))
    uniform = seed % 2 == 0
    xs = tuple(np.linspace(0.0, 10.0, n).tolist() if uniform
               else np.sort(rng.uniform(-5, 5, n)).tolist())
    if len(set(xs)) < n:
        pytest.skip("duplicate random abscissae")
    ys = tuple(rng.uniform(-3, 3, n).tolist())
    table, kern, speed = Table(xs, ys), _kernel(xs, ys, steps=False), SpeedTable(xs, ys)
    mus = tuple(abs(y) for y in ys)
    mu_table, mu_model = Table(xs, mus), TabulatedMu(xs, mus)
    for x in _probe(xs):
        assert table(x) == kern(x) == speed(x)
        assert mu_table(x) == mu_model(x)


def test_steps_take_the_value_after_the_step():
    xs, ys = (0.0, 0.45, 0.45, 0.69, 1.28), (0.0, 0.0, 1e5, 4.5e5, 6e5)
    table, kern, pwl = Table(xs, ys, strictly_increasing=False), _kernel(xs, ys, True), \
        PiecewiseLinear(xs, ys)
    for x in [*_probe(xs), 0.45, np.nextafter(0.45, 0.0)]:
        assert table(x) == kern(x) == pwl(x)
    assert table(0.45) == 1e5


def test_bad_tables_are_refused():
    with pytest.raises(ConfigError):
        Table((0.0, 1.0), (1.0,))
    with pytest.raises(ConfigError):
        Table((0.0, 0.0), (1.0, 2.0))
    with pytest.raises(ConfigError):
        Table((1.0, 0.0), (1.0, 2.0), strictly_increasing=False)
    with pytest.raises(ConfigError):
        Table((), ())
