"""Per-period cost of the sim's three 1 kHz messages: built as rclpy messages and serialized by
rclpy (what ``SimNode._publish`` in nodes/sim.py does), against the encoders of
``clutch_rig.rig.cdr_write`` writing the same bytes straight from the numbers (issue 11).

The state is a real one: the 13-DOF rig model (``build_rig_model("at13")``, as the sim builds
it) advanced ``--t`` simulated seconds into the 2-3 shift. Per loop period both ways produce
``/clock`` (rosgraph_msgs/Clock), ``state`` (clutch_msgs/PowertrainState) and ``friction``
(clutch_msgs/FrictionElementStates) from that ``SimState``:

* ``messages``: the body of ``SimNode._publish`` (stamp as a ``builtin_interfaces/Time``, fields
  set, arrays through ``.tolist()``, one nested message per friction element), then
  ``rclpy.serialization.serialize_message`` of each;
* ``encoders``: ``stamp_ns``, the element codes and value rows from the snapshots, then
  ``ClockEncoder`` / ``PowertrainStateEncoder`` / ``FrictionElementStatesEncoder.encode``.

With ``--publish`` the serialization step is instead a real rclpy publish (``publish(msg)``
against ``publish(bytes)``) on publishers with the sim's QoS (on ``/cdr_bench/...`` topics, a
free ROS domain, localhost discovery) and no subscriber: what the sim's loop pays for publishing
apart from what its readers cost the middleware.

Printed: microseconds per period (median of ``--repeat`` runs of ``--periods`` periods, min / max
beside it; the two ways alternate run by run), per message and in all, and the ratio
messages / encoders measured in this process. The machine is shared and noisy: only the ratio
means something, and nothing here is asserted anywhere.

    scripts/bench cdr [--periods 20000] [--repeat 7] [--t 0.5] [--publish] [--json]
    (or, in the ROS environment: python benchmarks/cdr_bench.py ...)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "ros2_ws" / "src" / "clutch_rig"))

from builtin_interfaces.msg import Time as TimeMsg
from clutch_msgs.msg import (
    FrictionElementState,
    FrictionElementStates,
    PowertrainState,
)
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from clutch_rig.bench.domain import free_domain_id
from clutch_rig.engine import SimState, Simulator, SolverOptions
from clutch_rig.rig.cdr_write import (
    ClockEncoder,
    FrictionElementStatesEncoder,
    PowertrainStateEncoder,
    stamp_ns,
)
from clutch_rig.rig.model import build_rig_model
from clutch_rig.state import ClutchState

Sink = Callable[[Any], object]  # serialize_message, or a publisher's publish
PARTS = ("clock", "state", "friction")


def _time_msg(t: float) -> TimeMsg:  # nodes/sim.py _time_msg
    sec, nsec = divmod(round(t * 1e9), 1_000_000_000)
    return TimeMsg(sec=sec, nanosec=nsec)


class Messages:
    """nodes/sim.py ``SimNode._publish`` (the 1 kHz part) with its messages made in __init__."""

    def __init__(self, state: SimState, areas: list[float], phase: Callable[[SimState], int],
                 sinks: tuple[Sink, Sink, Sink]) -> None:
        self._code = {s: int(s.msg_code) for s in ClutchState}
        self._areas, self._phase, self._sinks = areas, phase, sinks
        self._msg_clock = Clock()
        self._msg_state = PowertrainState()
        self._msg_state.coordinate_names = list(state.coordinate_names)
        self._msg_state.shaft_names = list(state.shaft_names)
        self._msg_friction = FrictionElementStates()
        self._msg_friction.elements = [FrictionElementState(name=e.name) for e in state.elements]

    def run_once(self, state: SimState) -> None:
        self.clock(state)
        self.state(state)
        self.friction(state)

    def clock(self, state: SimState) -> None:
        self._stamp = stamp = _time_msg(state.t)
        self._msg_clock.clock = stamp
        self._sinks[0](self._msg_clock)

    def state(self, state: SimState) -> None:
        m = self._msg_state
        m.header.stamp = self._stamp
        m.sim_time = state.t
        m.phase = self._phase(state)
        m.angle = state.q.tolist()
        m.angular_velocity = state.omega.tolist()
        m.angular_acceleration = state.alpha.tolist()
        m.shaft_torque = state.shaft_torque.tolist()
        self._sinks[1](m)

    def friction(self, state: SimState) -> None:
        fm = self._msg_friction
        fm.header.stamp = self._stamp
        fm.sim_time = state.t
        for em_, e, area in zip(fm.elements, state.elements, self._areas, strict=True):
            em_.state = self._code[e.state]
            em_.slip_speed = e.slip
            em_.transmitted_torque = e.torque
            em_.holding_torque = e.tst
            em_.shearing_torque = e.tint
            em_.normal_force = e.normal_force
            em_.apply_pressure = e.normal_force / area if area else float("nan")
            em_.friction_coefficient = e.mu
        self._sinks[2](fm)


class Encoders:
    """The same three messages through rig/cdr_write.py (the snippet proposed for sim.py)."""

    def __init__(self, state: SimState, areas: list[float], phase: Callable[[SimState], int],
                 sinks: tuple[Sink, Sink, Sink]) -> None:
        self._code = {s: int(s.msg_code) for s in ClutchState}
        self._areas, self._phase, self._sinks = areas, phase, sinks
        self._clock = ClockEncoder()
        self._state = PowertrainStateEncoder(state.coordinate_names, state.shaft_names)
        self._friction = FrictionElementStatesEncoder([e.name for e in state.elements])

    def run_once(self, state: SimState) -> None:
        self.clock(state)
        self.state(state)
        self.friction(state)

    def clock(self, state: SimState) -> None:
        self._stamp = stamp = stamp_ns(state.t)
        self._sinks[0](self._clock.encode(stamp))

    def state(self, state: SimState) -> None:
        self._sinks[1](self._state.encode(self._stamp, state.t, self._phase(state), state.q,
                                          state.omega, state.alpha, state.shaft_torque))

    def friction(self, state: SimState) -> None:
        nan = math.nan
        code = self._code
        self._sinks[2](self._friction.encode(
            self._stamp, state.t, [code[e.state] for e in state.elements],
            [(e.slip, e.torque, e.tst, e.tint, e.normal_force,
              e.normal_force / a if a else nan, e.mu)
             for e, a in zip(state.elements, self._areas, strict=True)]))


def _run(way: Messages | Encoders, state: SimState, periods: int) -> dict[str, float]:
    """Microseconds per period of each part and of all three."""
    clock = time.perf_counter
    spent = dict.fromkeys(PARTS, 0.0)
    parts = [(p, getattr(way, p)) for p in PARTS]
    for _ in range(periods):
        for name, part in parts:
            t0 = clock()
            part(state)
            spent[name] += clock() - t0
    out = {p: 1e6 * s / periods for p, s in spent.items()}
    out["total"] = sum(out.values())
    return out


def _total_only(way: Messages | Encoders, state: SimState, periods: int) -> float:
    """Microseconds per period of the three together, without per-part timer calls."""
    c, s, f = way.clock, way.state, way.friction
    t0 = time.perf_counter()
    for _ in range(periods):
        c(state)
        s(state)
        f(state)
    return 1e6 * (time.perf_counter() - t0) / periods


def _model_state(t: float) -> tuple[SimState, list[float], Callable[[SimState], int]]:
    model = build_rig_model("at13")
    sim = Simulator(model.network, SolverOptions(dt=1e-4, record=False))
    sim.advance(t)
    return sim.state, [e.area for e in model.network.frictions], model.phase


def _publishers() -> tuple[Any, tuple[Sink, Sink, Sink]]:
    """Publishers with the sim's QoS, on topics of the bench's own (no /clock of a rig)."""
    os.environ["ROS_DOMAIN_ID"] = str(free_domain_id())
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    import rclpy
    from rclpy.qos import qos_profile_sensor_data

    from clutch_rig.nodes.qos import RELIABLE

    rclpy.init()
    node = rclpy.create_node("cdr_bench", namespace="/cdr_bench")
    pubs = (node.create_publisher(Clock, "clock", RELIABLE),
            node.create_publisher(PowertrainState, "state", qos_profile_sensor_data),
            node.create_publisher(FrictionElementStates, "friction", qos_profile_sensor_data))
    return node, (pubs[0].publish, pubs[1].publish, pubs[2].publish)


def _check_same_messages(state: SimState, areas: list[float],
                         phase: Callable[[SimState], int]) -> None:
    """Both ways give the same three messages (compared as rclpy reads the encoders' bytes back:
    the printed form shows NaN alike and every float exactly; tests/rig/test_cdr_write.py
    compares the bytes)."""
    from rclpy.serialization import deserialize_message

    msgs: list[Any] = []
    raws: list[bytes] = []
    Messages(state, areas, phase, (msgs.append,) * 3).run_once(state)
    Encoders(state, areas, phase, (raws.append,) * 3).run_once(state)
    for msg, raw in zip(msgs, raws, strict=True):
        if str(deserialize_message(raw, type(msg))) != str(msg):
            raise SystemExit(f"the encoders' {type(msg).__name__} differs from the message's")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--periods", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--t", type=float, default=0.5, help="simulated time of the state [s]")
    ap.add_argument("--publish", action="store_true",
                    help="publish (no subscriber) instead of serialize_message")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    state, areas, phase = _model_state(a.t)
    _check_same_messages(state, areas, phase)
    node = None
    if a.publish:
        node, msg_sinks = _publishers()
        raw_sinks = msg_sinks
    else:
        msg_sinks = (serialize_message,) * 3
        raw_sinks = (bytes,) * 3  # the encoders' bytes as they are
    ways: dict[str, Messages | Encoders] = {"messages": Messages(state, areas, phase, msg_sinks),
            "encoders": Encoders(state, areas, phase, raw_sinks)}
    runs: dict[str, list[dict[str, float]]] = {w: [] for w in ways}
    for w in ways.values():
        _run(w, state, min(a.periods, 2000))  # warm up
    for _ in range(a.repeat):
        for name, w in ways.items():
            r = _run(w, state, a.periods)
            r["total_untimed"] = _total_only(w, state, a.periods)
            runs[name].append(r)
    if node is not None:
        import rclpy

        node.destroy_node()
        rclpy.try_shutdown()
    keys = [*PARTS, "total", "total_untimed"]
    med = {w: {k: statistics.median(r[k] for r in rs) for k in keys} for w, rs in runs.items()}
    report = {
        "sink": "publish" if a.publish else "serialize_message",
        "coordinates": len(state.coordinate_names), "shafts": len(state.shaft_names),
        "elements": len(state.elements), "periods": a.periods, "repeat": a.repeat,
        "us_per_period": med,
        "min_max": {w: {k: (min(r[k] for r in rs), max(r[k] for r in rs)) for k in keys}
                    for w, rs in runs.items()},
        "ratio_messages_over_encoders": {k: med["messages"][k] / med["encoders"][k]
                                         for k in keys},
    }
    if a.json:
        print(json.dumps(report, indent=1))
        return 0
    print(f"at13 state: {report['coordinates']} coordinates, {report['shafts']} shafts, "
          f"{report['elements']} friction elements; then {report['sink']}; "
          f"{a.repeat} x {a.periods} periods (median [min, max] us per period)")
    for k in keys:
        cells = []
        for way in ways:
            lo, hi = report["min_max"][way][k]
            cells.append(f"{way} {med[way][k]:7.2f} [{lo:.2f}, {hi:.2f}]")
        print(f"  {k:14s} " + "   ".join(cells)
              + f"   ratio {report['ratio_messages_over_encoders'][k]:5.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
