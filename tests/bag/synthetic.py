"""Deterministic synthetic rig data: a 2-3 upshift shaped like the paper's, as plain field dicts.

Shared by the pure bag tests (encoded with mcap-ros2-support) and the peer publisher processes
(filled into clutch_msgs objects), so every recorded message can be regenerated from its index and
compared field by field.  Times: message ``i`` of a 1 kHz stream is at ``sim_time = i * DT``.
"""

from __future__ import annotations

import math
from typing import Any

from clutch_rig.state import ElementStateCode, EventKind

DT = 1e-3
COORDINATES = ["engine", "turbine", "clutch_drum", "c1_hub", "carrier", "output", "vehicle"]
SHAFTS = ["input_shaft", "c1_shaft", "output_shaft", "driveline"]
T_TORQUE = 0.50  # torque phase starts (C1 closes)
T_INERTIA = 0.80  # B1 breaks away, inertia phase
T_LOCK = 1.22  # C1 locks: third gear
JUDDER_HZ = 12.0
JUDDER_AMP = 40.0  # N m, driveline torque oscillation amplitude right after lock
DRIVELINE_MEAN = 300.0

# clutch_msgs/PowertrainState PHASE_SECOND_GEAR, PHASE_TORQUE, PHASE_INERTIA, PHASE_THIRD_GEAR
PHASE_SECOND, PHASE_TORQUE, PHASE_INERTIA, PHASE_THIRD = 0, 1, 2, 3
# clutch_msgs/FrictionElementState and StickSlipEvent wire codes (named once in clutch_rig.state;
# tests/physics/test_models.py checks them against the .msg files)
STUCK, SLIPPING, OPEN = (int(ElementStateCode.STUCK), int(ElementStateCode.SLIPPING),
                         int(ElementStateCode.OPEN))
LOCK, BREAK_AWAY, EV_OPEN, CLOSE = (EventKind.LOCK.msg_code, EventKind.BREAK_AWAY.msg_code,
                                    EventKind.OPEN.msg_code, EventKind.CLOSE.msg_code)


def _stamp(t: float) -> dict[str, Any]:
    ns = round(t * 1e9) + 1_700_000_000 * 10**9
    return {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": ""}


def phase_at(t: float) -> int:
    if t < T_TORQUE:
        return PHASE_SECOND
    if t < T_INERTIA:
        return PHASE_TORQUE
    if t < T_LOCK:
        return PHASE_INERTIA
    return PHASE_THIRD


def c1_slip(t: float) -> float:
    if t < T_INERTIA:
        return 120.0
    if t < T_LOCK:
        return 120.0 * (T_LOCK - t) / (T_LOCK - T_INERTIA)
    return 0.0


def judder(t: float) -> float:
    """Decaying oscillation after lock-up (0 before)."""
    if t < T_LOCK:
        return 0.0
    tau = t - T_LOCK
    return math.exp(-3.0 * tau) * math.sin(2 * math.pi * JUDDER_HZ * tau)


def powertrain_state(i: int) -> dict[str, Any]:
    t = i * DT
    slip = c1_slip(t)
    j = judder(t)
    w_out = 100.0 + 5.0 * t
    w_hub = w_out * 1.4
    w_drum = w_hub + slip
    vel = [w_drum + 2.0, w_drum + 1.0, w_drum, w_hub, w_out * 1.1, w_out, w_out * 0.3]
    acc = [0.0] * len(COORDINATES)
    acc[2] = -120.0 / (T_LOCK - T_INERTIA) if T_INERTIA <= t < T_LOCK else 0.0
    acc[2] += 900.0 * j + 50.0 * math.sin(2 * math.pi * 3.0 * t)
    acc[3] = 7.0 + 600.0 * j + 20.0 * math.sin(2 * math.pi * 3.0 * t)
    acc[5] = 5.0 + 100.0 * j
    torques = [
        150.0 + 10.0 * math.sin(2 * math.pi * 2.0 * t),
        (200.0 if t >= T_TORQUE else 0.0) + 20.0 * j,
        250.0 + 30.0 * j,
        DRIVELINE_MEAN + JUDDER_AMP * j,
    ]
    return {
        "header": _stamp(t),
        "sim_time": t,
        "phase": phase_at(t),
        "coordinate_names": list(COORDINATES),
        "angle": [w * t for w in vel],
        "angular_velocity": vel,
        "angular_acceleration": acc,
        "shaft_names": list(SHAFTS),
        "shaft_torque": torques,
    }


def _element(name: str, t: float) -> dict[str, Any]:
    if name == "C1":
        slip = c1_slip(t)
        tst = 0.0 if t < T_TORQUE else 400.0 * min(1.0, (t - T_TORQUE) / 0.5) + 50.0
        state = OPEN if t < T_TORQUE else (SLIPPING if t < T_LOCK else STUCK)
        tint = 220.0 + 30.0 * judder(t) if state == STUCK else math.nan
        trans = 0.0 if state == OPEN else (0.8 * tst if state == SLIPPING else tint)
        pressure = 0.0 if t < T_TORQUE else 4e5 + 6e5 * min(1.0, (t - T_TORQUE) / 0.6)
    else:
        slip = 0.0 if t < T_INERTIA else -60.0 * min(1.0, (t - T_INERTIA) / 0.4)
        tst = max(0.0, 500.0 * (1.0 - t / T_INERTIA)) if t < T_INERTIA else 0.0
        state = STUCK if t < T_INERTIA else OPEN
        tint = 180.0 if state == STUCK else math.nan
        trans = 180.0 if state == STUCK else 0.0
        pressure = max(0.0, 8e5 * (1.0 - t / T_INERTIA))
    return {
        "name": name,
        "state": state,
        "slip_speed": slip,
        "transmitted_torque": trans,
        "holding_torque": tst,
        "shearing_torque": tint,
        "normal_force": pressure * 0.01,
        "apply_pressure": pressure,
        "friction_coefficient": 0.12 + 0.01 * math.tanh(slip / 10.0),
    }


def friction_states(i: int) -> dict[str, Any]:
    t = i * DT
    return {
        "header": _stamp(t),
        "sim_time": t,
        "elements": [_element("C1", t), _element("B1", t)],
    }


EVENT_TIMES = [
    (T_TORQUE, "C1", CLOSE, math.nan, 50.0),
    (T_INERTIA, "B1", BREAK_AWAY, 190.0, 0.0),
    (T_INERTIA + 0.001, "B1", EV_OPEN, math.nan, 0.0),
    (T_LOCK, "C1", LOCK, 220.0, 450.0),
]


def event(k: int) -> dict[str, Any]:
    t, element, kind, tint, tst = EVENT_TIMES[k % len(EVENT_TIMES)]
    t += (k // len(EVENT_TIMES)) * 10.0  # repeats (for long runs) are later in sim time
    return {
        "header": _stamp(t),
        "element": element,
        "kind": kind,
        "sim_time": t,
        "shearing_torque": tint,
        "holding_torque": tst,
    }


def diagnostics(i: int) -> dict[str, Any]:
    t = i * 0.1
    return {
        "header": _stamp(t),
        "sim_time": t,
        "real_time_factor": 1.0,
        "steps": i * 1000,
        "deadline_misses": 0,
        "step_time_p50": 2e-5,
        "step_time_p99": 4e-5,
        "commands_accepted": i,
        "commands_rejected": 0,
        "command_timeout": False,
        "status": "running",
    }


def index_of(sim_time: float, dt: float = DT) -> int:
    return round(sim_time / dt)


def values_equal(a: Any, b: Any) -> bool:
    """Exact equality with NaN == NaN (floats are binary64 on both sides)."""
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(values_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict):
        return all(values_equal(v, _get(b, k)) for k, v in a.items())
    return a == b


def _get(obj: Any, key: str) -> Any:
    if isinstance(obj, dict):
        return obj[key]
    return getattr(obj, key)


def to_plain(obj: Any) -> Any:
    """Decoded (mcap-ros2 dynamic) or rclpy message -> dict/list/scalars."""
    if isinstance(obj, (str, bytes, bool, int, float)) or obj is None:
        return obj
    if isinstance(obj, (list, tuple)):
        return [to_plain(x) for x in obj]
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if hasattr(obj, "get_fields_and_field_types"):
        return {k: to_plain(getattr(obj, k)) for k in obj.get_fields_and_field_types()}
    if hasattr(obj, "__slots__"):
        return {k.lstrip("_"): to_plain(getattr(obj, k.lstrip("_"))) for k in obj.__slots__}
    return {k: to_plain(v) for k, v in vars(obj).items() if not k.startswith("_")}
