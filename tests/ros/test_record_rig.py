"""The recorder on the real rig (issue 9, items 2 and 3): a demo-style run of the installed
recorder, sim and shift controller, started the way ``scripts/demo`` starts them -- the shift
only once the recorder reports ``all N rig topics matched`` (the controller's command writer
among them) and the sim itself sees its readers -- and the bag read back with the independent
``mcap`` reader (tests/bag/integrity.py)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from tests.bag.integrity import chunk_order, command_accounting, stamp_clock

from ._bag_helpers import RECORD, StderrLines
from .conftest import INSTALL, PEERS, _require_ros, free_domain_id

pytestmark = pytest.mark.ros

LIB = INSTALL / "clutch_rig" / "lib" / "clutch_rig"
#: the sim's loop period at its default publish_rate of 1 kHz (params/sim.yaml)
PERIOD_NS = 1_000_000
DURATION = 1.5  # simulated seconds: through the torque and inertia phases of the 2-3 shift


@dataclass(frozen=True)
class RigRun:
    bag: Path
    sim_code: int | None
    sim_log: str
    rec_log: str


#: a second rig on the domain (another test run on this shared machine picked the same id)
FOREIGN = ("matched /clutch_rig/state: 2", "matched /clutch_rig/diagnostics: 2",
           "matched /clutch_rig/cmd/apply_pressure: 2")


def _run_rig(d: Path, during: Callable[[subprocess.Popen[str]], None] | None = None,
             duration: float = DURATION) -> RigRun:
    """One demo-style run; ``during(recorder)`` is called once the shift has started."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(free_domain_id()),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", RMW_IMPLEMENTATION="rmw_fastrtps_cpp",
               PYTHONUNBUFFERED="1")
    bag = d / "rig.mcap"
    procs: list[subprocess.Popen[str]] = []
    files: list[Any] = []

    def start(cmd: list[str | Path], log: Path | None) -> subprocess.Popen[str]:
        err: Any = subprocess.PIPE
        if log is not None:
            err = open(log, "w")  # closed below
            files.append(err)
        p = subprocess.Popen([str(c) for c in cmd], env=env, stdout=subprocess.DEVNULL,
                             stderr=err, text=True)
        procs.append(p)
        return p

    try:
        rec = start([RECORD, "-o", bag], None)
        rec_err = StderrLines(rec)
        sim = start([LIB / "sim", "--ros-args", "-p", "auto_start:=false",
                     "-p", f"duration:={duration}", "-p", "exit_on_finish:=true"], d / "sim.log")
        ctl = start([LIB / "shift_controller"], d / "ctl.log")
        # every rig topic has a publisher, the controller's command writer among them (the
        # controller runs on sim time: it may send nothing before the sim runs); the controller
        # reads /clock (and friction only for a slip trigger), so the recorder is the state reader
        rec_err.wait("all 8 rig topics matched", 90)
        starter = subprocess.run(
            [sys.executable, str(PEERS / "start_when_ready.py"), "60", "/clutch_rig/state:1",
             "/clutch_rig/friction:1", "/clutch_rig/events:1", "/clutch_rig/diagnostics:1"],
            env=env, capture_output=True, text=True, timeout=120)
        assert starter.returncode == 0, starter.stderr
        if during is not None:
            during(rec)
        sim.wait(timeout=duration * 30 + 60)
        ctl.send_signal(signal.SIGINT)
        ctl.wait(timeout=30)
        rec_log = rec_err.stop(signal.SIGINT)
        assert rec.returncode == 0, rec_log
        return RigRun(bag, sim.returncode, (d / "sim.log").read_text(), rec_log)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
        for f in files:
            f.close()


@pytest.fixture(scope="module")
def rig_run(tmp_path_factory: pytest.TempPathFactory) -> RigRun:
    """One run on a domain of its own: if the recorder saw a second publisher of the rig's
    topics (someone else's rig on the same domain), the run is repeated on another domain
    (up to 3 times) -- such a bag says nothing about this rig."""
    _require_ros()
    logs = []
    for _attempt in range(3):
        run = _run_rig(tmp_path_factory.mktemp("rig"))
        if not any(f in run.rec_log for f in FOREIGN):
            return run
        logs.append(run.rec_log[-1500:])
    pytest.fail("another rig shared the domain on every attempt:\n" + "\n".join(logs))


def test_run_finished_and_recorded(rig_run: RigRun) -> None:
    assert rig_run.sim_code == 0, rig_run.sim_log[-3000:]
    for topic in ("/clutch_rig/state", "/clutch_rig/friction", "/clutch_rig/events",
                  "/clutch_rig/diagnostics", "/clutch_rig/cmd/apply_pressure", "/clock",
                  "/rosout"):
        assert f"first message on {topic}" in rig_run.rec_log, (topic, rig_run.rec_log)


def test_bag_commands_match_the_sims_count(rig_run: RigRun) -> None:
    """Issue 9 item 2 over a demo-style run: the apply-pressure (and turbine-torque) commands the
    recorder logged equal the ones the sim counted (accepted + rejected) between two of its
    diagnostics messages, up to the commands in flight at the two ends
    (tests/bag/integrity.py command_accounting).

    Why not the whole run: the controller answers every state message, also while the sim waits
    for start_shift, so commands flow before the recorder has matched the controller; the sim
    counted those and they are not in the bag. The shift is only started once the recorder has
    them, so every command of the shift is (test_bag_holds_every_command_from_the_first shows
    "from the first one" exactly, with a publisher that starts on the recorder's word). At the
    window's ends a command published just before a diagnostics message may be taken by the sim
    just after it: the bound is the recorded commands published within one worst transit time
    before either end (computed from the bag, not assumed)."""
    acc = command_accounting(rig_run.bag)
    print(f"\n{acc}\ndifference {acc.difference}")
    assert acc.first_command_ns is not None and acc.all_matched_ns is not None
    assert acc.bag_in_window > 1000 * DURATION  # 2 per period, through the whole run
    assert abs(acc.difference) <= acc.in_flight, acc


def test_log_time_order_within_every_chunk(rig_run: RigRun) -> None:
    chunks = chunk_order(rig_run.bag)
    print(f"\n{len(chunks)} chunks, {sum(c.messages for c in chunks)} messages")
    assert len(chunks) >= 3
    bad = [c for c in chunks if c.inversions]
    assert not bad, bad


def test_stamps_agree_with_clock(rig_run: RigRun) -> None:
    """Issue 9 acceptance: a stamped message is within one period (1 ms) of /clock, or /clock
    is absent. /clock "at the message's time" is taken as the newest /clock the sim published
    before the message (source timestamps: one clock, publication order). The issue says "at
    its log time", but reception order across topics is the transport's, not the timebase's: a
    reliable /clock sample that had to be resent holds the later ones back by ~100 ms while the
    best-effort state flows on (seen: state 113 ms ahead of the /clock logged before it); that
    offset is printed, not asserted.

    Strictly within one period for what the sim publishes with /clock in the same loop period
    (state, friction, events, diagnostics). A command is stamped by the controller with the
    stamp of the state it answers (nodes/shift_controller.py), so it trails /clock by the
    controller's reaction time -- ~1 ms, more while this shared machine stalls the controller;
    asserting that would assert speed. Nor is "never ahead of the newest /clock" exact for them:
    the sim thread can be preempted between publishing state(t) and /clock(t) while the
    controller answers (seen in a demo on the loaded machine: 77 ms), and a recorder stalled
    ~100 ms loses best-effort states (seen: 110 ms). For the commands the test asserts the
    timebase instead: every stamp is a sim time of this run (0 .. the last state's stamp) and
    none trails /clock by more than the run; ahead/behind/unanswered are printed."""
    from tests.bag.integrity import COMMAND_TOPICS, SIM_TOPICS, clock_messages

    n_clock = clock_messages(rig_run.bag)
    stamps = stamp_clock(rig_run.bag)
    for topic, st in stamps.items():
        print(f"\n{topic}: {st}")
    assert n_clock > 1000 * DURATION, "the sim publishes /clock every period while recorded"
    for topic in SIM_TOPICS:
        st = stamps[topic]
        assert st.messages > 0 and st.worst_ns <= PERIOD_NS, (topic, st)
    assert stamps["/clutch_rig/state"].messages > 1000 * DURATION
    for topic in COMMAND_TOPICS:
        if topic in stamps:
            st = stamps[topic]
            assert 0 <= st.first_ns <= st.last_ns <= stamps["/clutch_rig/state"].last_ns, st
            assert st.behind_ns <= 1e9 * DURATION, (topic, st)  # not another timebase


def test_a_stalled_recorder_loses_no_period(tmp_path: Path) -> None:
    """Issue 9 "nothing lost" / issue 11 (a subscriber the machine stalls): the recorder is
    SIGSTOPped for 0.5 s (every thread of it, the middleware's receive threads too) while the rig
    runs; the bag still holds /clock, state and friction of every loop period 0 .. DURATION.
    0.5 s, not longer: the recorder's readers hold ``--depth`` 1000 messages per topic, and on
    waking the middleware fills them faster than the recorder takes them (a 1 s stall, 1000
    periods, lost 21 /clock samples to that bound in one CI run).

    What this needs (nodes/transport.py): the rig's processes run with 65536-deep shared-memory
    ports and 8 MiB segments; with Fast DDS's 512 descriptors and 512 KiB a 0.4 s stall lost a
    232 ms run of all three (measured); /clock, state and friction are read best effort with a
    1 s history. Expected
    stamps: one per period of the sim's 1 kHz loop (params/sim.yaml publish_rate), k ms for
    k = 0 .. 1000 * DURATION, each published once whatever the loop's lateness (it steps one
    period per pass and never skips one)."""
    from tests.bag.integrity import CLOCK, stamps_by_topic

    _require_ros()

    def stall(rec: subprocess.Popen[str]) -> None:
        time.sleep(0.3)
        rec.send_signal(signal.SIGSTOP)
        try:
            time.sleep(0.5)
        finally:
            rec.send_signal(signal.SIGCONT)

    run = _run_rig(tmp_path, during=stall, duration=2.0)
    assert run.sim_code == 0, run.sim_log[-3000:]
    stamps = stamps_by_topic(run.bag)
    expected = {k * PERIOD_NS for k in range(2001)}
    for topic in (CLOCK, "/clutch_rig/state", "/clutch_rig/friction"):
        missing = sorted(expected - stamps.get(topic, set()))
        assert not missing, (topic, len(missing), missing[:3], missing[-3:])
