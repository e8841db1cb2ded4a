"""Which network the rig runs, and how its commands map onto the simulator's inputs."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..engine import SimState
from ..errors import ConfigError
from ..network import Network, load_network, packaged_config

__all__ = ["PHASE_UNKNOWN", "RigModel", "build_rig_model"]

PHASE_UNKNOWN = 255  # clutch_msgs/PowertrainState.PHASE_UNKNOWN


@dataclass(frozen=True)
class RigModel:
    network: Network
    element_inputs: dict[str, str]  # command element name -> simulator input name
    torque_input: str | None  # simulator input overridden by the turbine-torque command
    phase: Callable[[SimState], int]  # shift phase code of a state


class _PhaseCache:
    """``phase(state)`` of a function of the named elements' states only (the 2-3 shift's
    phase reads C1's and B1's), asked once per combination of their states: the sim asks every
    loop period, and the phase changes only at a transition. For the states of one network
    (one order of its elements)."""

    def __init__(self, reads: tuple[str, ...], phase: Callable[[SimState], int]) -> None:
        self._reads = reads
        self._at: tuple[int, ...] | None = None  # their places in a state's elements
        self._phase = phase
        self._known: dict[tuple[object, ...], int] = {}

    def __call__(self, state: SimState) -> int:
        elements = state.elements
        at = self._at
        if at is None:  # a network's elements come in one order in every state of it
            names = [e.name for e in elements]
            at = self._at = tuple(names.index(n) for n in self._reads)
        key = tuple([elements[i].state for i in at])
        code = self._known.get(key)
        if code is None:
            code = self._known[key] = self._phase(state)
        return code


def build_rig_model(model: str = "at13", friction: str = "positive", damping: bool = True,
                    physics_dt: float = 1e-4) -> RigModel:
    """``at13`` (the 13-DOF powertrain with the nominal 2-3 upshift inputs of
    :func:`clutch_rig.powertrain.shift.build_shift`, the same as ``clutch-rig shift``), ``fourdof``
    (Table 1) or a path to a network YAML. Every friction element is commandable by its name."""
    if model == "at13":
        from ..powertrain.shift import (
            B1_INPUT,
            C1_INPUT,
            TURBINE_INPUT,
            ShiftOptions,
            build_shift,
            phase_of,
        )

        if friction not in ("positive", "negative"):
            raise ConfigError(f"friction must be 'positive' or 'negative', got {friction!r}")
        setup = build_shift(ShiftOptions(friction=friction, damping=damping,  # type: ignore[arg-type]
                                         dt=physics_dt, record=False))
        net = setup.network
        return RigModel(net, {e.name: e.input_name for e in net.frictions}, TURBINE_INPUT,
                        _PhaseCache((C1_INPUT, B1_INPUT), lambda s: int(phase_of(s))))
    path = packaged_config(model) if model == "fourdof" else model
    net = load_network(path)
    return RigModel(net, {e.name: e.input_name for e in net.frictions}, None,
                    lambda s: PHASE_UNKNOWN)
