"""Control ownership without ROS: the first publisher claims a command channel, the others are
refused (and counted as NOT_IN_CONTROL by the runtime) until the owner is gone or released."""

from __future__ import annotations

from clutch_rig.engine import Simulator, SolverOptions
from clutch_rig.rig.commands import CommandGate, CommandLimits, Rejection
from clutch_rig.rig.control import Claim, ControlArbiter
from clutch_rig.rig.model import build_rig_model
from clutch_rig.rig.runtime import RigRuntime, RuntimeOptions

A, B, C = b"A" * 16, b"B" * 16, b"C" * 16


class Graph:
    """Stand-in for the ROS graph: which publishers exist, and how often it was asked."""

    def __init__(self, *present: bytes) -> None:
        self.present = set(present)
        self.asked = 0

    def __call__(self, channel: str, source: bytes | None) -> bool:
        self.asked += 1
        return source in self.present


def test_first_publisher_claims_and_others_are_refused() -> None:
    changes: list[Claim] = []
    now = {"t": 0.0}
    graph = Graph(A, B)
    arb = ControlArbiter(graph, changes.append, recheck=0.1, clock=lambda: now["t"])
    assert arb.admit("pressure", A)
    assert arb.admit("pressure", A)
    assert not arb.admit("pressure", B)
    assert arb.owner("pressure") == A
    assert changes == [Claim("pressure", A, None, "claimed")]
    # channels are independent
    assert arb.admit("torque", B) and arb.owner("torque") == B


def test_graph_is_asked_at_most_once_per_recheck_while_refusing() -> None:
    now = {"t": 0.0}
    graph = Graph(A, B)
    arb = ControlArbiter(graph, recheck=0.1, clock=lambda: now["t"])
    arb.admit("pressure", A)
    for _ in range(1000):  # a flood from B within one recheck period: one graph query
        assert not arb.admit("pressure", B)
    assert graph.asked == 1
    now["t"] = 0.15
    assert not arb.admit("pressure", B)
    assert graph.asked == 2


def test_owner_gone_hands_over_to_the_next_publisher() -> None:
    changes: list[Claim] = []
    now = {"t": 0.0}
    graph = Graph(A, B)
    arb = ControlArbiter(graph, changes.append, recheck=0.1, clock=lambda: now["t"])
    arb.admit("pressure", A)
    assert not arb.admit("pressure", B)
    graph.present.discard(A)  # A's publisher left the graph
    assert not arb.admit("pressure", B)  # not asked again within the recheck period
    now["t"] = 0.2
    assert arb.admit("pressure", B)
    assert arb.owner("pressure") == B
    assert changes[-1] == Claim("pressure", B, A, "taken over: the previous owner is gone")
    assert not arb.admit("pressure", A)  # A is back: B holds control now


def test_release_frees_every_channel() -> None:
    changes: list[Claim] = []
    arb = ControlArbiter(Graph(A, B, C), changes.append)
    arb.admit("pressure", A)
    arb.admit("torque", B)
    released = arb.release()
    assert {(c.channel, c.previous) for c in released} == {("pressure", A), ("torque", B)}
    assert not arb.held("pressure") and arb.admit("pressure", C)
    assert arb.release("nothing-held") == []


def test_runtime_counts_foreign_commands_and_never_applies_them() -> None:
    dt = 1e-4
    model = build_rig_model("fourdof", physics_dt=dt)
    sim = Simulator(model.network, SolverOptions(dt=dt, record=False))
    gate = CommandGate(frozenset(model.element_inputs), CommandLimits(max_pressure=1e5))
    rt = RigRuntime(sim, model.element_inputs, model.torque_input, gate,
                    RuntimeOptions(period=1e-3, physics_dt=dt, command_timeout=0.0),
                    arbiter=ControlArbiter(Graph(A, B)))
    ref = Simulator(model.network, SolverOptions(dt=dt, record=False))
    assert rt.submit_pressure("clutch", 2500.0, source=A).accepted
    for _ in range(5):
        v = rt.submit_pressure("clutch", 9000.0, source=B)
        assert not v.accepted and v.reason is Rejection.NOT_IN_CONTROL
    rt.step()
    ref.set_override("clutch", 2500.0)
    for _ in range(10):
        ref.advance(dt)
    assert rt.sim.state.elements[0].normal_force == ref.state.elements[0].normal_force
    assert (gate.accepted, gate.rejected, gate.reasons[Rejection.NOT_IN_CONTROL]) == (1, 5, 5)
    rt.reset()  # a reset releases control
    assert rt.submit_pressure("clutch", 100.0, source=B).accepted
