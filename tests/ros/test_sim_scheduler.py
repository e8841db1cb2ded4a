"""The sim's physics thread scheduler, as the log and ``/diagnostics`` show it (review finding A).

While paced (``real_time_factor`` > 0) the physics thread asks for SCHED_FIFO at
``thread_priority`` (default 10, nodes/sim.py). Where the OS refuses it, the node logs a WARNING
naming the parameter and the ways out, and its /diagnostics report says which scheduler it runs
on (key ``scheduler``, rig/health.py).

Real processes: the installed sim executable, started directly or under ``setpriv`` with
CAP_SYS_NICE dropped from its inheritable and bounding sets (util-linux, Debian 12: a process
without CAP_SYS_NICE and with RLIMIT_RTPRIO 0 -- the default here, ``ulimit -r`` -- may not set
SCHED_FIFO, sched(7)); a small rclpy peer reads /diagnostics. Nothing timed is asserted: the
shift is not started (``auto_start`` false), every wait is for a condition with a generous
timeout.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from typing import Any

import pytest

from .conftest import INSTALL

pytestmark = pytest.mark.ros

SIM = INSTALL / "clutch_rig" / "lib" / "clutch_rig" / "sim"
#: the sim's /diagnostics status name (nodes/diagnostics.py: "<node's full name>: <task>")
SIM_STATUS = "clutch_rig/sim: physics loop"

#: prints the values of the first sim report whose ``scheduler`` key is final (the physics
#: thread has asked), as JSON; exits 1 after argv[2] seconds without one
_PROBE = r'''
import json, sys, time, rclpy
from diagnostic_msgs.msg import DiagnosticArray
name, timeout = sys.argv[1], float(sys.argv[2])
rclpy.init(); n = rclpy.create_node("scheduler_probe")
found = []
def on_diag(msg):
    for s in msg.status:
        values = {kv.key: kv.value for kv in s.values}
        scheduler = values.get("scheduler", "not asked for yet")
        if s.name == name and "not asked for yet" not in scheduler:
            found.append(values)
n.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
end = time.monotonic() + timeout
while time.monotonic() < end and not found:
    rclpy.spin_once(n, timeout_sec=0.05)
if not found:
    sys.exit(f"no {name} report with a scheduler within {timeout} s")
print(json.dumps(found[0]))
'''


def _fifo_permitted() -> bool:
    """Whether a process started as this one is may set SCHED_FIFO 10 (a child: this test
    process keeps its scheduler)."""
    code = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))"
    return subprocess.run([sys.executable, "-c", code], capture_output=True,
                          timeout=60).returncode == 0


def _scheduler_of(spawn: Any, python: str, prefix: list[str], *params: str) -> tuple[
        dict[str, str], str]:
    """Starts the paced, not started sim (with ``prefix`` before its executable and ``params``),
    waits for its report; returns the report's values and the sim's stderr (its log)."""
    ros = ["-p", "auto_start:=false", "-p", "cpu_dma_latency:=-1"]
    for p in params:
        ros += ["-p", p]
    sim = spawn(*prefix, SIM, "--ros-args", *ros)
    probe = spawn(python, "-c", _PROBE, SIM_STATUS, "90")
    try:
        out, err = probe.communicate(timeout=150)
    except subprocess.TimeoutExpired:
        probe.kill()
        out, err = probe.communicate()
    sim.terminate()
    try:
        _o, sim_err = sim.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        sim.kill()
        _o, sim_err = sim.communicate()
    assert probe.returncode == 0, f"{err[-2000:]}\nsim: {sim_err[-3000:]}"
    values: dict[str, str] = json.loads(out)
    return values, sim_err


def test_refused_sched_fifo_warns_and_diagnostics_say_so(spawn, python) -> None:
    setpriv = shutil.which("setpriv")
    assert setpriv, "setpriv (util-linux) not found"
    # the sim without CAP_SYS_NICE; RLIMIT_RTPRIO 0 as well (a root process ignores the limit
    # only through that capability), so the refusal does not depend on this shell's ulimit
    prefix = [setpriv, "--inh-caps=-sys_nice", "--bounding-set=-sys_nice", "--",
              "prlimit", "--rtprio=0", "--"]
    values, log = _scheduler_of(spawn, python, prefix)
    # sched_setscheduler(2): EPERM, "Operation not permitted" (strerror)
    assert values["scheduler"] == "normal (SCHED_FIFO refused: Operation not permitted)", (
        values, log[-3000:])
    warn = [line for line in log.splitlines() if "[WARN]" in line and "SCHED_FIFO" in line]
    assert warn, log[-3000:]
    assert "thread_priority 10 refused" in warn[0], warn
    assert "CAP_SYS_NICE" in warn[0] and "thread_priority:=0" in warn[0], warn


def test_default_gets_sched_fifo(spawn, python) -> None:
    if not _fifo_permitted():
        pytest.skip(f"this user (uid {os.getuid()}) may not set SCHED_FIFO")
    values, log = _scheduler_of(spawn, python, [])
    assert values["scheduler"] == "SCHED_FIFO 10", (values, log[-3000:])
    assert "physics thread at SCHED_FIFO priority 10" in log, log[-3000:]
    assert "refused" not in log, log[-3000:]


def test_thread_priority_0_asks_for_nothing_and_does_not_warn(spawn, python) -> None:
    setpriv = shutil.which("setpriv")
    assert setpriv, "setpriv (util-linux) not found"
    # refused if asked for (as in the first test): no warning shows it was not asked for
    prefix = [setpriv, "--inh-caps=-sys_nice", "--bounding-set=-sys_nice", "--",
              "prlimit", "--rtprio=0", "--"]
    values, log = _scheduler_of(spawn, python, prefix, "thread_priority:=0")
    assert values["scheduler"] == "normal (thread_priority 0)", (values, log[-3000:])
    assert "SCHED_FIFO" not in log, log[-3000:]


def test_default_takes_commands_by_arrival_flags(spawn, python) -> None:
    """The sim's command topics are taken from only when rcl's new-message callback flagged a
    command (nodes/arrival.py, registered by the intake at start): the sim warns when it could
    not register it and takes every period instead; its start-up line says which."""
    values, log = _scheduler_of(spawn, python, [])
    assert values, log[-3000:]
    assert "command topics taken from when a command arrived" in log, log[-3000:]
    assert "not only when a command arrived" not in log, log[-3000:]
