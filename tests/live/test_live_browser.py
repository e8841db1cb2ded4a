"""The live view in a real browser, during a demo run.

Real parts only: the installed ``sim`` (paused, then one 2.5 s 2-3 upshift in real time),
``shift_controller`` and ``live`` on a private localhost-only ROS domain; headless Debian
Chromium loads a page (served over HTTP on localhost) that uses the Foxglove WebSocket protocol
client from npm (@foxglove/ws-protocol) and a ROS 2 CDR decoder from npm
(@foxglove/rosmsg2-serialization with @foxglove/rosmsg for the schema text), connects to the live
server, subscribes to the state, friction and diagnostics topics and decodes them in the page.

1. Before the controller runs, the page advertises a topic it may not publish (refused), and on
   the apply-pressure topic, once as CDR and once as JSON, sends a malformed message (dropped by
   live with a log line) and a well-formed command (0 Pa for C1: accepted by the gate, and no
   change to the shift, whose C1 is open in 2nd gear): with no other command source on the
   domain, the sim's own counters (its RigDiagnostics, decoded in the page) must go from 0
   accepted to exactly 2 accepted, 0 rejected.
2. Then the sim's control of the command topic (claimed by live's publisher) is released, the
   controller starts and claims it (none of its commands refused) and the shift runs; the page
   must see the phase sequence
   2nd -> torque -> inertia -> 3rd (PowertrainState.PHASE_* = 0, 1, 2, 3) in messages whose values
   are all finite, and draw them; the test saves a screenshot of that plot. The state topic is
   best effort: a phase may be missing only where the page's sim time jumped (messages lost
   while live or the browser was held up; docs/live.md), which the test reports as a warning.
"""

from __future__ import annotations

import itertools
import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from tests.live.browser import (
    WEB,
    build_page,
    chromium,
    http_server,
    require_browser_tools,
)

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[2]
LIB = REPO / "ros2_ws" / "install" / "clutch_rig" / "lib" / "clutch_rig"
PEERS = Path(__file__).parent / "peers"
NS = "/clutch_rig"
REMAP = ("--ros-args", "-r", f"__ns:={NS}")
DURATION = 2.5  # simulated seconds of the demo run (scripts/lib/demo.py default)
PUBLISH_RATE = 1000.0  # Hz: the sim's default publish_rate (nodes/sim.py)
# the page must decode at least a tenth of the run's states (2500 at 1 kHz): the state topic is
# best effort, and a loaded machine may drop some, but not most
MIN_STATES = int(DURATION * PUBLISH_RATE / 10)
PHASES = [0, 1, 2, 3]  # clutch_msgs/PowertrainState: PHASE_SECOND_GEAR .. PHASE_THIRD_GEAR
NEUTRAL = 4  # clutch_msgs/PowertrainState.PHASE_NEUTRAL
TIMEOUT = 180.0  # s for each wait: generous, the machine is shared and may be loaded
OUT = REPO / "out" / "live"


class Lines:
    """Lines of a process's stream, collected by a thread."""

    def __init__(self, stream: Any) -> None:
        self.lines: list[str] = []
        self.queue: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._pump, args=(stream,), daemon=True).start()

    def _pump(self, stream: Any) -> None:
        for line in stream:
            self.lines.append(line)
            self.queue.put(line)

    def text(self) -> str:
        return "".join(self.lines)

    def wait_for(self, text: str, timeout: float, proc: subprocess.Popen[str] | None = None,
                 context: str | Callable[[], str] = "") -> str:
        """The first line containing ``text``; fails on the timeout or when ``proc`` ends, with
        ``context`` (called then, if callable: what the other processes said by the time of the
        failure, not at the start of the wait)."""
        deadline = time.monotonic() + timeout
        for line in list(self.lines):
            if text in line:
                return line
        while True:
            try:
                line = self.queue.get(timeout=0.2)
            except queue.Empty:
                ended = proc is not None and proc.poll() is not None
                if ended or time.monotonic() > deadline:
                    why = f"exit {proc.returncode}" if ended and proc else "timed out"
                    said = context() if callable(context) else context
                    raise AssertionError(f"{why} waiting for {text!r}:\n{self.text()[-4000:]}"
                                         f"\n{said}") from None
                continue
            if text in line:
                return line


def _stacks(*procs: subprocess.Popen[str]) -> str:
    """Every thread's stack of each running process (py-spy, when it is installed; a failure
    message only)."""
    spy = shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy"))
    if not Path(spy).exists():
        return ""
    out = []
    for proc in procs:
        if proc.poll() is None:
            r = subprocess.run([spy, "dump", "--pid", str(proc.pid)], capture_output=True,
                               text=True, timeout=60)
            out.append(f"\n-- stacks of {proc.args[0] if isinstance(proc.args, list) else proc.pid}"
                       f":\n{r.stdout[-6000:]}{r.stderr[-500:]}")
    return "".join(out)


def _ended(proc: subprocess.Popen[str], name: str) -> str:
    """What a process that has ended said (for a failure message); '' while it runs."""
    if proc.poll() is None:
        return ""
    return f"\n{name} exited {proc.returncode}:\n{proc.stderr.read()[-3000:]}"  # type: ignore[union-attr]


def _phases_lost_in_gaps(phases: list[int], gaps: list[float], firsts: list[int]) -> list[int]:
    """The phases of PHASES the page's stream skipped where it lost messages: between the first
    appearance of one phase of ``firsts`` and that of the next, a phase of PHASES that lies
    between them counts as lost when the page's sim time stepped by more than one publish
    period at any phase change in that stretch (``gaps[i]``: the step into ``phases[i]``); a
    phase skipped without such a step is not returned, and the caller fails on it."""
    period = 1.0 / PUBLISH_RATE
    lost = []
    for a, b in itertools.pairwise(firsts):
        skipped = [p for p in PHASES if a < p < b]
        i, j = phases.index(a), phases.index(b)
        if skipped and max(gaps[i + 1:j + 1]) > 1.5 * period:
            lost += skipped
    return lost


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _png_colour_counts(path: Path) -> tuple[tuple[int, int], int, int]:
    from PIL import Image

    with Image.open(path) as img:
        assert img.format == "PNG"
        rgb = img.convert("RGB")
        colours = rgb.getcolors(maxcolors=1 << 20) or []
        size = rgb.size

    def near(c: tuple[int, int, int], ref: tuple[int, int, int]) -> bool:
        return all(abs(a - b) <= 40 for a, b in zip(c, ref, strict=True))

    red = sum(n for n, c in colours if near(c, (0xD6, 0x27, 0x28)))  # the page's C1 slip line
    blue = sum(n for n, c in colours if near(c, (0x1F, 0x77, 0xB4)))  # its turbine line
    return size, red, blue


# The page subscribes to each topic as soon as it is advertised, and foxglove-sdk 0.30 may refuse
# such a subscription (it sends the advertisement before it can take subscriptions to the channel:
# docs/live.md); the page then subscribes again. "forced": its first subscription to the
# diagnostics is made to a channel id the server does not have, so that the retry is always taken.
REFUSE = {"plain": None, "forced": f"{NS}/diagnostics"}


@pytest.mark.parametrize("refusal", sorted(REFUSE))
def test_live_view_in_headless_chromium(spawn, ros_domain_env, python, tmp_path,
                                        refusal: str) -> None:
    require_browser_tools()
    site = build_page(tmp_path / "site")

    sim = spawn(LIB / "sim", *REMAP, "-p", "auto_start:=false", "-p", f"duration:={DURATION}",
                "-p", "exit_on_finish:=true")
    live = spawn(LIB / "live", "--port", "0", *REMAP)
    live_log = Lines(live.stderr)
    line = live_log.wait_for("serving ws://", TIMEOUT, live)
    ws_url = line.split("serving ", 1)[1].split()[0]
    assert ws_url.startswith("ws://127.0.0.1:"), line

    shot = tmp_path / "live_plot.png"
    with http_server(site) as base, chromium(tmp_path / "profile") as cdp:
        page_url = (f"{base}/index.html?ws={ws_url}&ns={NS}&until={DURATION - 0.05}"
                    "&pressure=0.0")
        if REFUSE[refusal]:
            page_url += f"&refuse={REFUSE[refusal]}"
        driver = subprocess.Popen(
            ["node", str(WEB / "drive.mjs"), cdp, page_url, str(shot), str(3 * TIMEOUT)],
            cwd=WEB, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            out = Lines(driver.stdout)
            # 1. client publish while nothing else commands the sim
            out.wait_for('"stage":"command_accepted"', TIMEOUT, driver,
                         lambda: live_log.text()[-6000:] + _ended(sim, "sim")
                         + _stacks(live, sim))
            # 2. the shift. The page's commands (through live's publisher) claimed control of the
            # command topic: release it, so that the controller can claim it; start the shift
            # once the controller is up and the sim sees live reading its state (the lean
            # controller reads /clock, not the state)
            release = spawn(python, PEERS / "sim_service.py", NS, "release_control", str(TIMEOUT))
            assert release.wait(timeout=TIMEOUT + 30) == 0, release.stderr.read()
            ctl = spawn(LIB / "shift_controller", *REMAP)
            Lines(ctl.stderr).wait_for("2-3 shift controller", TIMEOUT, ctl)
            cpu0, t0 = _cpu_seconds(live.pid), time.monotonic()
            starter = spawn(python, PEERS / "sim_service.py", NS, "start_shift", str(TIMEOUT), "1")
            assert starter.wait(timeout=TIMEOUT + 30) == 0, (
                starter.stderr.read() + "\nlive said:\n" + live_log.text()[-3000:])
            try:
                sim_code = sim.wait(timeout=TIMEOUT)
            except subprocess.TimeoutExpired:
                sim.terminate()
                sim_code = sim.wait(timeout=30)
            assert sim_code == 0, sim.stderr.read()[-3000:]
            cpu1, t1 = _cpu_seconds(live.pid), time.monotonic()
            try:
                driver_code = driver.wait(timeout=TIMEOUT)
            except subprocess.TimeoutExpired:
                driver_code = None
            assert driver_code == 0, (out.text()[-4000:], live_log.text()[-3000:],
                                      sim.stderr.read()[-3000:])
        finally:
            if driver.poll() is None:
                driver.kill()
                driver.wait()
    final = [json.loads(ln) for ln in out.lines if ln.startswith('{"result"')]
    assert final, out.text()[-4000:]
    result = final[-1]["result"]

    # the same schemas and encodings as the rig's bags
    assert result["schemas"][f"{NS}/state"] == {
        "name": "clutch_msgs/msg/PowertrainState", "encoding": "ros2msg",
        "messageEncoding": "cdr"}
    assert "clientPublish" in result["serverCapabilities"]
    state = result["state"]
    said = json.dumps(state)  # whole: pytest shortens the repr of a dict message
    assert state["count"] >= MIN_STATES, said
    assert state["nonFinite"] == 0 and state["finite"] == state["count"], said
    # 2nd -> torque -> inertia -> 3rd: each phase first appears in that order, the run starts in
    # 2nd and ends in 3rd (as tests/ros/test_rig.py judges the sim's own stream: a controller
    # stalled by a loaded machine may make a phase boundary flicker, not reorder the phases)
    # The page's own two C1 commands (0 Pa, accepted by the sim) can open C1 for a moment
    # when they land in the inertia phase, before the controller's next command: the stream then
    # passes through PHASE_NEUTRAL (4) and back (seen once in a clean-clone CI run: 0 1 2 4 2 0
    # ... 3). That is the commanded physics, not a decoding fault, so neutral is left out of the
    # order check; any other phase out of order still fails it.
    phases = state["phases"]
    assert phases[0] == PHASES[0] and phases[-1] == PHASES[-1], said
    firsts = [p for i, p in enumerate(phases) if p not in phases[:i] and p != NEUTRAL]
    assert firsts == sorted(firsts) and set(firsts) <= set(PHASES), said
    lost = _phases_lost_in_gaps(phases, state["phaseGaps"], firsts)
    assert [p for p in PHASES if p not in firsts] == lost, said
    if lost:
        # the state topic is best effort and the viewer's backlog is bounded: a machine that
        # stalls live or the browser long enough loses messages (seen once in a clean-clone CI
        # run: 2nd -> inertia -> 3rd, the 240 ms torque phase not received). A phase may be
        # missing only where the page saw sim time jump; said so, as a warning
        warnings.warn(f"the page lost the messages of phase(s) {lost} (largest step of the "
                      f"stream {state['maxGap'] * 1e3:.0f} ms of sim time): {said}", stacklevel=1)
    assert state["lastSimTime"] >= DURATION - 0.05, said
    assert result["friction"]["c1Found"] >= MIN_STATES, (result, live_log.text())

    # the page's command reached the sim's gate and was accepted; the malformed one never did
    if REFUSE[refusal]:
        # the forced refusal was answered, and the retry is what delivered the diagnostics
        assert result["resubscribed"].get(REFUSE[refusal]) == 1, result["resubscribed"]
    cmd = result["command"]
    assert (cmd["baselineAccepted"], cmd["baselineRejected"]) == (0, 0), cmd
    assert (cmd["acceptedAfter"], cmd["rejectedAfter"]) == (2, 0), cmd  # one CDR, one JSON
    # the controller claimed control after the release: none of its commands were refused
    assert result["diagnostics"]["last"]["status"] == "finished", result["diagnostics"]
    assert result["diagnostics"]["last"]["rejected"] == 0, result["diagnostics"]
    log = live_log.text()
    assert "refused client" in log and f"advertisement of '{NS}/state'" in log, log
    assert f"may publish {NS}/cmd/apply_pressure" in log, log
    assert f"may publish {NS}/cmd/apply_pressure [clutch_msgs/msg/ApplyPressureCommand] as json" \
        in log, log
    assert "dropped a malformed cdr message" in log, log
    assert "dropped a malformed json message" in log, log

    # the live node is still up after the bad input; it stops cleanly
    assert live.poll() is None, log
    live.send_signal(signal.SIGINT)
    assert live.wait(timeout=30) == 0, live_log.text()[-3000:]

    size, red, blue = _png_colour_counts(shot)
    assert size == (980, 540)
    assert red > 200 and blue > 200, (red, blue)  # both plot lines were drawn
    OUT.mkdir(parents=True, exist_ok=True)
    shutil.copy(shot, OUT / "live_plot.png")
    cpu = 100.0 * (cpu1 - cpu0) / (t1 - t0)
    (OUT / "live_cpu.txt").write_text(
        f"live node CPU {cpu:.1f} % of one core over {t1 - t0:.1f} s wall (the shift, one "
        f"browser client on state, friction, diagnostics); {state['count']} states decoded\n")
    print(f"\nlive node CPU {cpu:.1f} % over {t1 - t0:.1f} s; screenshot {OUT / 'live_plot.png'}",
          file=sys.stderr)


def test_a_phase_counts_as_lost_only_across_a_gap() -> None:
    """The judge of the order check above, on streams written out by hand (1 ms publish period:
    a step of 1 ms between messages loses nothing)."""
    assert _phases_lost_in_gaps([0, 2, 3], [0, 0.3, 0.001], [0, 2, 3]) == [1]
    assert _phases_lost_in_gaps([0, 2, 3], [0, 0.001, 0.001], [0, 2, 3]) == []
    assert _phases_lost_in_gaps([0, 1, 2, 3], [0, 0.2, 0.001, 0.001], [0, 1, 2, 3]) == []
    # the jump may be at a flicker before the next phase's first message
    assert _phases_lost_in_gaps([0, 4, 0, 3], [0, 0.001, 0.5, 0.001], [0, 3]) == [1, 2]
