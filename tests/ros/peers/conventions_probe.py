"""Peer process: looks at the rig the way ROS tools do (graph, parameters, /diagnostics, joint
states), through rclpy's own APIs, and writes one JSON document (issue 13 acceptance).

Usage: conventions_probe.py MODE OUT.json TIMEOUT_S [ARG ...] [--ros-args -r __ns:=/other]

The probe's node is ``conventions_probe`` in ``/clutch_rig`` unless remapped; every rig name it
uses is relative, so a remapped probe looks at a remapped rig.

Modes:

* ``graph NODE...``: waits until every NODE is in the probe's namespace, then records
  ``get_node_names_and_namespaces()`` and each NODE's subscriptions and publishers
  (``get_subscriber_names_and_types_by_node``, ``get_publisher_names_and_types_by_node``), and
  the /diagnostics status names seen within TIMEOUT_S.
* ``run SECONDS``: waits for a first message of the (paused) sim on ``state``, ``joint_states``
  and ``/diagnostics`` (so its writers have matched this reader), calls ``sim/start_shift``,
  then records SECONDS of ``state`` and ``joint_states`` (by stamp), the phases, the sim's
  /diagnostics reports and the last ``diagnostics`` (RigDiagnostics). Ends early when the sim's
  report is ERROR.
* ``params``: describes every parameter of ``sim`` and ``shift_controller``, sets the changes
  given as NAME=JSON_VALUE args on ``sim`` one call each (the result: successful, reason), then
  reads the parameters back and records RigDiagnostics and the sim's /diagnostics for TIMEOUT_S.
"""

from __future__ import annotations

import faulthandler
import json
import sys
import time
from typing import Any

import rclpy
from clutch_msgs.msg import PowertrainState, RigDiagnostics
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from clutch_rig.rig.teardown import exit_deadline

# a crash in the native layers (seen once on 18 Dec 2026: SIGSEGV, nothing on stderr) prints
# the Python stacks to stderr, which the tests show
faulthandler.enable()

LATCHED = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     history=HistoryPolicy.KEEP_LAST, depth=100)
SENSOR_DEEP = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE,
                         history=HistoryPolicy.KEEP_LAST, depth=5000)
LEVELS = {b"\x00": "OK", b"\x01": "WARN", b"\x02": "ERROR", b"\x03": "STALE"}


def stamp_ns(stamp: Any) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class Probe:
    def __init__(self) -> None:
        self.node = rclpy.create_node("conventions_probe", namespace="/clutch_rig")
        self.ns = self.node.get_namespace()
        self.reports: list[dict[str, Any]] = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 100)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            self.reports.append({"name": s.name, "level": LEVELS.get(bytes(s.level), "?"),
                                 "message": s.message, "hardware_id": s.hardware_id,
                                 "values": {kv.key: kv.value for kv in s.values},
                                 "stamp_ns": stamp_ns(msg.header.stamp)})

    def spin_for(self, seconds: float, until: Any = lambda: False) -> bool:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.02)
            if until():
                return True
        return bool(until())

    def sim_reports(self) -> list[dict[str, Any]]:
        own = f"{self.ns.strip('/')}/sim: ".lstrip("/")
        return [r for r in self.reports if r["name"].startswith(own)]

    def call(self, srv_type: Any, name: str, request: Any, timeout: float) -> Any:
        client = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise SystemExit(f"service {name} not found")
        future = client.call_async(request)
        rclpy.spin_until_future_complete(self.node, future, timeout_sec=timeout)
        self.node.destroy_client(client)
        if future.result() is None:
            raise SystemExit(f"service {name} did not answer")
        return future.result()


def graph(p: Probe, timeout: float, nodes: list[str]) -> dict[str, Any]:
    n = p.node

    def present() -> bool:
        have = set(n.get_node_names_and_namespaces())
        return all((name, p.ns) in have for name in nodes)

    waits: list[tuple[str, bool, float]] = []  # (what, reached, seconds): for a failure's message

    def wait(what: str, until: Any) -> bool:
        t0 = time.monotonic()
        ok = p.spin_for(timeout, until)
        waits.append((what, ok, round(time.monotonic() - t0, 2)))
        return ok

    found = wait("nodes", present)
    # the endpoints of a node are known a little after the node itself: wait for each node's
    # /rosout publisher (every node has one) and then for the reports of every node
    def endpoints_known() -> bool:
        try:
            return all(n.get_publisher_names_and_types_by_node(name, p.ns) for name in nodes)
        except _rclpy.NodeNameNonExistentError:  # the graph cache can drop a node for a moment
            return False

    wait("endpoints", endpoints_known)
    names = {f"{p.ns.strip('/')}/{name}: " for name in nodes}
    wait("reports", lambda: all(any(r["name"].startswith(k) for r in p.reports) for k in names))
    p.spin_for(1.0)  # the sim's command subscriptions are listed by now (created with the node)
    return {
        "found": found,
        "waits": waits,
        "namespace": p.ns,
        "nodes": sorted(n.get_node_names_and_namespaces()),
        "subscriptions": {name: sorted(t for t, _ty in
                                       n.get_subscriber_names_and_types_by_node(name, p.ns))
                          for name in nodes},
        "publishers": {name: sorted(t for t, _ty in
                                    n.get_publisher_names_and_types_by_node(name, p.ns))
                       for name in nodes},
        "diagnostics": sorted({(r["name"], r["hardware_id"]) for r in p.reports}),
        # who reads and writes /clock, and how reliably (the controller: best effort)
        "clock_endpoints": sorted(
            (side, i.node_name, i.qos_profile.reliability.name)
            for side, infos in (("publisher", n.get_publishers_info_by_topic("/clock")),
                                ("subscription", n.get_subscriptions_info_by_topic("/clock")))
            for i in infos if i.node_name in nodes),
    }


def run(p: Probe, timeout: float, seconds: float) -> dict[str, Any]:
    states: dict[int, dict[str, Any]] = {}
    joints: dict[int, dict[str, Any]] = {}
    phases: list[tuple[int, float]] = []
    rig: list[RigDiagnostics] = []

    def on_state(m: PowertrainState) -> None:
        states[stamp_ns(m.header.stamp)] = {
            "names": list(m.coordinate_names), "angle": list(m.angle),
            "omega": list(m.angular_velocity), "sim_time": m.sim_time}
        if not phases or phases[-1][0] != m.phase:
            phases.append((m.phase, m.sim_time))

    def on_joints(m: JointState) -> None:
        joints[stamp_ns(m.header.stamp)] = {
            "names": list(m.name), "position": list(m.position), "velocity": list(m.velocity),
            "effort": list(m.effort), "frame_id": m.header.frame_id}

    n = p.node
    n.create_subscription(PowertrainState, "state", on_state, SENSOR_DEEP)
    n.create_subscription(JointState, "joint_states", on_joints, SENSOR_DEEP)
    n.create_subscription(RigDiagnostics, "diagnostics", rig.append, LATCHED)
    ready = p.spin_for(timeout, lambda: bool(states and joints and p.sim_reports()))
    if not ready:
        raise SystemExit(f"no first message: state {len(states)}, joint_states {len(joints)}, "
                         f"sim /diagnostics {len(p.sim_reports())}")
    # counted before the call: a sim that diverges at once reports ERROR while the call waits
    t_start = len(p.sim_reports())
    started = p.call(Trigger, "sim/start_shift", Trigger.Request(), timeout).success
    p.spin_for(seconds, lambda: any(r["level"] == "ERROR" for r in p.sim_reports()))
    p.spin_for(1.5)  # the last reports (an ERROR report is the sim's last message)
    last = rig[-1] if rig else None
    common = sorted(set(states) & set(joints))
    return {
        "started": started,
        "n_state": len(states), "n_joints": len(joints), "n_common": len(common),
        "mismatches": [k for k in common if (
            joints[k]["names"] != states[k]["names"]
            or joints[k]["position"] != states[k]["angle"]
            or joints[k]["velocity"] != states[k]["omega"])][:5],
        "efforts_empty": all(not joints[k]["effort"] for k in common),
        "example": {"state": states[common[-1]], "joints": joints[common[-1]]} if common else None,
        "distinct_positions": len({tuple(joints[k]["position"]) for k in common}),
        "joint_stamps_ns": sorted(joints),
        "phases": phases,
        "reports_before_start": p.sim_reports()[:t_start],
        "reports": p.sim_reports()[t_start:],
        "all_reports": p.reports,
        "rig": None if last is None else {
            "status": last.status, "commands_accepted": last.commands_accepted,
            "commands_rejected": last.commands_rejected, "command_timeout": last.command_timeout,
            "pressure_controller": last.pressure_controller},
    }


def _value(v: Any) -> ParameterValue:
    if isinstance(v, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v)
    if isinstance(v, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)
    if isinstance(v, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)
    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=str(v))


def _plain(v: ParameterValue) -> Any:
    return {ParameterType.PARAMETER_BOOL: v.bool_value,
            ParameterType.PARAMETER_INTEGER: v.integer_value,
            ParameterType.PARAMETER_DOUBLE: v.double_value,
            ParameterType.PARAMETER_STRING: v.string_value}.get(v.type)


def params(p: Probe, timeout: float, changes: list[str]) -> dict[str, Any]:
    rig: list[RigDiagnostics] = []
    p.node.create_subscription(RigDiagnostics, "diagnostics", rig.append, LATCHED)
    out: dict[str, Any] = {"descriptors": {}, "set": [], "values": {}}
    for node in ("sim", "shift_controller"):
        names = p.call(ListParameters, f"{node}/list_parameters", ListParameters.Request(),
                       timeout).result.names
        described = p.call(DescribeParameters, f"{node}/describe_parameters",
                           DescribeParameters.Request(names=list(names)), timeout).descriptors
        out["descriptors"][node] = {d.name: {
            "description": d.description, "read_only": d.read_only, "type": d.type,
            "float_range": [[r.from_value, r.to_value] for r in d.floating_point_range],
            "int_range": [[r.from_value, r.to_value] for r in d.integer_range],
        } for d in described}
    p.spin_for(timeout, lambda: bool(rig) and rig[-1].commands_accepted > 0)
    out["before"] = {"accepted": rig[-1].commands_accepted if rig else None,
                     "rejected": rig[-1].commands_rejected if rig else None}
    n_reports = len(p.sim_reports())
    for change in changes:
        name, text = change.split("=", 1)
        value = json.loads(text)
        res = p.call(SetParameters, "sim/set_parameters", SetParameters.Request(
            parameters=[Parameter(name=name, value=_value(value))]), timeout).results[0]
        out["set"].append({"name": name, "value": value, "successful": res.successful,
                           "reason": res.reason})
    names = sorted({c.split("=", 1)[0] for c in changes})
    got = p.call(GetParameters, "sim/get_parameters", GetParameters.Request(names=names),
                 timeout).values
    out["values"] = {name: _plain(v) for name, v in zip(names, got, strict=True)}
    rejected_before = rig[-1].commands_rejected if rig else 0
    p.spin_for(timeout, lambda: bool(rig) and rig[-1].commands_rejected > rejected_before + 100
               and any(r["level"] == "WARN" for r in p.sim_reports()[n_reports:]))
    out["after"] = {"accepted": rig[-1].commands_accepted if rig else None,
                    "rejected": rig[-1].commands_rejected if rig else None}
    out["reports_after"] = p.sim_reports()[n_reports:]
    return out


def main() -> int:
    args = remove_ros_args(sys.argv)[1:]
    mode, out_path, timeout, rest = args[0], args[1], float(args[2]), args[3:]
    with rclpy.init():
        p = Probe()
        if mode == "graph":
            doc = graph(p, timeout, rest)
        elif mode == "run":
            doc = run(p, timeout, float(rest[0]))
        elif mode == "params":
            doc = params(p, timeout, rest)
        else:
            raise SystemExit(f"unknown mode {mode}")
        with open(out_path, "w") as fh:
            json.dump(doc, fh, indent=1)
        exit_deadline(0, "conventions_probe")  # the result is out: the teardown cannot hang
        p.node.destroy_node()
    return 0


if __name__ == "__main__":
    sys.exit(main())
