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


def build_rig_model(model: str = "at13", friction: str = "positive", damping: bool = True,
                    physics_dt: float = 1e-4) -> RigModel:
    """``at13`` (the 13-DOF powertrain with the nominal 2-3 upshift inputs of
    :func:`clutch_rig.powertrain.shift.build_shift`, the same as ``clutch-rig shift``), ``fourdof``
    (Table 1) or a path to a network YAML. Every friction element is commandable by its name."""
    if model == "at13":
        from ..powertrain.shift import TURBINE_INPUT, ShiftOptions, build_shift, phase_of

        if friction not in ("positive", "negative"):
            raise ConfigError(f"friction must be 'positive' or 'negative', got {friction!r}")
        setup = build_shift(ShiftOptions(friction=friction, damping=damping,  # type: ignore[arg-type]
                                         dt=physics_dt, record=False))
        net = setup.network
        return RigModel(net, {e.name: e.input_name for e in net.frictions}, TURBINE_INPUT,
                        lambda s: int(phase_of(s)))
    path = packaged_config(model) if model == "fourdof" else model
    net = load_network(path)
    return RigModel(net, {e.name: e.input_name for e in net.frictions}, None,
                    lambda s: PHASE_UNKNOWN)
