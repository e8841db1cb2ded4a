"""``clutch-rig shift [--friction positive|negative] [--no-damping] [...] --json --out DIR``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..jsonio import dumps, write_json
from . import parse_sets, progress_bar

__all__ = ["register", "run"]


def register(sub: Any) -> None:
    p = sub.add_parser("shift", help="the full-throttle 2-3 upshift of the 13-DOF powertrain",
                       description="2nd gear -> torque phase -> inertia phase -> 3rd gear "
                       "(paper section 3.3); prints event times and stick-slip events.")
    p.add_argument("--friction", choices=["positive", "negative"], default="positive",
                   help="C1 friction curve of Fig 9 (default positive)")
    p.add_argument("--no-damping", action="store_true", help="remove every damper")
    p.add_argument("--pressure-oscillation", metavar="AMP_PCT@HZ", default=None,
                   help="constant C1 apply-pressure oscillation, e.g. 2.5@80")
    p.add_argument("--pressure-burst", metavar="KPA@HZ:T0:DURATION", default=None,
                   help="transient oscillation added to the C1 pressure, e.g. 200@80:1.05:0.25")
    p.add_argument("--ramp-at", type=float, default=None,
                   help="time of the final C1 apply ramp (s, default 1.28)")
    p.add_argument("--turbine-oscillation", type=float, default=None, metavar="PCT",
                   help="turbine-torque oscillation amplitude (%%) at the turbine's speed")
    p.add_argument("--t-end", type=float, default=2.5, help="simulated time (s)")
    p.add_argument("--dt", type=float, default=1e-4, help="physics step (s)")
    p.add_argument("--tint", choices=["exact", "paper"], default="exact",
                   help="shearing torque: exact constraint torque or the paper's eqs 26-27")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="override an at13.yaml parameter (e.g. C1_slope=5e4)")
    p.add_argument("--out", default=None, help="directory for result.npz/events/summary/shift.json")
    p.add_argument("--json", action="store_true", help="print the JSON report")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def options_from_args(args: argparse.Namespace) -> Any:
    from ..powertrain.shift import ShiftOptions, parse_burst, parse_oscillation

    return ShiftOptions(
        friction=args.friction, damping=not args.no_damping,
        pressure_oscillation=(parse_oscillation(args.pressure_oscillation)
                              if args.pressure_oscillation else None),
        pressure_burst=parse_burst(args.pressure_burst) if args.pressure_burst else None,
        ramp_at=args.ramp_at, turbine_oscillation=args.turbine_oscillation, t_end=args.t_end,
        dt=args.dt, tint_method=args.tint, overrides=parse_sets(args.set))


def run(args: argparse.Namespace) -> int:
    from ..errors import ConfigError
    from ..powertrain.shift import run_shift

    try:
        opts = options_from_args(args)
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    bar = progress_bar(args, opts.t_end, "shift")
    try:
        # the energy terms are only in result.npz (the report and metrics do not read them;
        # ~40-60 ms of a nominal shift's result)
        report, result, _sim = run_shift(opts, progress=bar.callback(),
                                         energy=bool(args.out))
    finally:
        bar.close()
    data = report.to_dict()
    if result is not None:
        from ..metrics import MetricOptions, friction_area, shift_metrics, trace_from_result

        area = friction_area(_sim.network.friction("C1").geometry)
        po = opts.pressure_oscillation
        data["metrics"] = shift_metrics(trace_from_result(result, area=area),
                                        MetricOptions(forcing_hz=po[1] if po else None))
    if args.out:
        # result.npz / events.json / summary.json, then shift.json, all strict JSON (jsonio)
        d = Path(args.out)
        d.mkdir(parents=True, exist_ok=True)
        if result is not None:
            result.save(d)
        write_json(d / "shift.json", data)
        data["result_dir"] = str(d)
    if args.json:
        print(dumps(data))
    else:
        print(f"torque phase {data['torque_phase_start']}, inertia phase "
              f"{data['inertia_phase_start']}, lock-up {data['lockup']} s; "
              f"{len(data['stick_slip'])} lock/break-away events; "
              f"C1 break-aways after first lock: {data['c1_break_aways_after_first_lock']}")
    return 0
