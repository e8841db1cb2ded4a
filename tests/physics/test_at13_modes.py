"""13-DOF modal analysis vs Table 5 and the negative-slope stability list (paper section 3.1).

Table 5 (2nd gear, mu' = 0, no damping): 1.3, 7.0, 28.5, 28.6 (within 5 %), 117 Hz (within 10 %);
195 and 553 Hz are reported beside ours (docs/at13.md explains the difference).  Section 3.1: a
negative C1 slope destabilises 553, 195, 117, 28.6 and 7 Hz; 28.5 and 1.3 Hz stay stable.
Section 3.3: damped 3rd-gear shuffle 10.3 Hz.
"""

from __future__ import annotations

import argparse
import json

import pytest

from clutch_rig.powertrain.modes import PAPER_TABLE5, gear_modes, match_table5


@pytest.fixture(scope="module")
def second():
    return gear_modes("2")


def _near(modes, f):
    return min(modes, key=lambda m: abs(m.frequency_hz - f))


def test_table5_driveline_modes_within_5pct(second) -> None:
    freqs = sorted(m.frequency_hz for m in second.modes)
    for paper, ours in zip((1.3, 7.0, 28.5, 28.6), freqs[:4], strict=True):
        assert ours == pytest.approx(paper, rel=0.05), (paper, ours)


def test_table5_hub_mode_within_10pct(second) -> None:
    hub = max(second.modes, key=lambda m: m.shares["c1_hub"])
    assert hub.frequency_hz == pytest.approx(117.0, rel=0.10)
    assert hub.shares["c1_hub"] > 0.5        # "mainly local: C1 clutch hub"


def test_mode_shapes_match_descriptions(second) -> None:
    m13 = _near(second.modes, 1.3)
    assert m13.shares["right_wheel"] + m13.shares["left_wheel"] > 0.95   # diff to tyres, local
    assert m13.shares["turbine"] < 1e-6
    shuffle = _near(second.modes, 7.0)
    assert shuffle.shares["turbine"] > 0.5                               # global shuffle
    m285 = _near(second.modes, 28.5)
    assert m285.shares["right_hub"] + m285.shares["left_hub"] > 0.95


def test_semi_global_modes_reported_beside_195_553(second) -> None:
    rows = match_table5(second)
    ours = {r["paper_hz"]: r["model_hz"] for r in rows}
    # documented values (docs/at13.md): 140.2 and 489.9 Hz in the 2nd-gear configuration
    assert ours[195.0] == pytest.approx(140.2, rel=0.01)
    assert ours[553.0] == pytest.approx(489.9, rel=0.01)
    # ... while the C1-locked (3rd-gear) configuration has 195.7 and 546.2 Hz (docs)
    third = sorted(m.frequency_hz for m in gear_modes("3").modes)
    assert any(abs(f - 195.0) / 195.0 < 0.015 for f in third)
    assert any(abs(f - 553.0) / 553.0 < 0.015 for f in third)


def test_negative_slope_unstable_modes_vs_paper() -> None:
    gm = gear_modes("2", friction_slope=-1e-4)
    first7 = sorted(gm.modes, key=lambda m: m.frequency_hz)[:7]
    flags = {paper: gm.is_unstable(m) for (paper, _), m in zip(PAPER_TABLE5, first7,
                                                                 strict=True)}
    assert flags == {1.3: False, 7.0: True, 28.5: False, 28.6: True, 117.0: True,
                     195.0: True, 553.0: True}
    pos = gear_modes("2", friction_slope=1e-4)
    assert not pos.unstable()
    # g = mu' Ns Rm F
    rm = 2 * (0.0635**3 - 0.051**3) / (3 * (0.0635**2 - 0.051**2))
    assert gm.coupling == pytest.approx(-1e-4 * 8 * rm * gm.clutch_force)


def test_hub_mode_not_stabilised_by_damping() -> None:
    # paper 3.1: "The local C1 clutch hub mode is not made stable by adding these damping
    # parameters" -- with all Table 4 dampers a -1e-4 slope still destabilises it
    gm = gear_modes("2", friction_slope=-1e-4, damping=True)
    hub = max(gm.modes, key=lambda m: m.shares["c1_hub"])
    assert gm.is_unstable(hub)


def test_third_gear_damped_shuffle_vs_paper() -> None:
    gm = gear_modes("3", damping=True)
    shuffle = min((m for m in gm.modes if m.frequency_hz > 3), key=lambda m: m.frequency_hz)
    assert shuffle.frequency_hz == pytest.approx(10.3, rel=0.05)   # paper: 10.3 Hz damped


def test_modes_cli_json(capsys) -> None:
    from clutch_rig.commands import modes as cmd

    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    cmd.register(sub)
    args = parser.parse_args(["modes", "at13", "--gear", "2", "--friction-slope=-1e-4",
                              "--json"])
    assert args.func(args) == 0
    data = json.loads(capsys.readouterr().out)
    assert {"frequency_hz", "shares"} <= set(data["modes"][0])
    assert set(data["modes"][0]["shares"]) >= {"turbine", "drum", "c1_hub", "ring"}
    assert len(data["unstable_hz"]) >= 5
