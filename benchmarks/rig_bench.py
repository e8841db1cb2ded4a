"""Rig benchmark (issue 11): the demo's process set together in real time for 60 s.

Starts, on a free localhost-only ROS domain, what ``scripts/demo`` starts -- the installed
``sim`` (13-DOF 2-3 shift, real-time factor 1, waiting for ``~/start_shift``), the
``shift_controller`` and ``record`` to a temporary bag -- plus the live viewer bridge ``live``
with ``--live``. It starts the shift the way the demo does (once the recorder has matched the rig's
topics and seen the first command, and the sim sees the controller and the recorder) and then
measures for ``--seconds``:

* **CPU** of each process (user + system time from /proc over the window, % of one core; the
  busiest threads), the total of the process set, and the whole machine's busy share;
* **late periods**: every state message in the bag against the time its sim time is due (one
  per period; reception at the recorder), split with the null-loop peers of
  :mod:`clutch_rig.bench.peer` (one pinned to each CPU) into the machine's -- lateness no more
  than the stall time the peers saw since the run of late states began -- and the node's own,
  in quiet time (:func:`clutch_rig.bench.rigprobe.late_states`); the sim's own deadline-miss
  counter (``RigDiagnostics``) is printed beside it;
* **loop work** p50/p99: the sim's rolling 10 000-period percentiles, taken at every 10 000th
  period (disjoint windows; the largest p99 of them bounds the whole run's p99 from above), and
  from the sim's period trace (its ``period_trace`` parameter: every period's start and work)
  over all periods of the window and over those in quiet time (no peer stall near the period's
  start, :func:`clutch_rig.bench.periods.loop_work`): the target's figure;
* **command-to-state latency** p50/p99, what a controller gets: from the reception of an apply
  pressure command to the reception of the first ``friction`` message whose C1 ``apply_pressure``
  is that command's, both received by the recorder (so one clock, one observer; the bag holds
  both). The controller runs the paper's C1 pressure oscillation at a frequency whose 1 kHz
  samples do not repeat for 10 s (2.5 % at 777000 / 10001 Hz), so every command carries a value
  of its own (:func:`clutch_rig.bench.rigprobe.command_latency`). Also printed: the lag
  in sim time from the state a command answers (its stamp) to the state that shows it;
* **state messages lost by the recorder**: gaps in the sim time of ``/clutch_rig/state`` (and
  ``friction``) in the bag.

``--flood`` adds two publishers of 10 kHz each for the whole window: one of bad commands (apply
pressure for an element the model lacks), one of good ones (a turbine torque on the otherwise
unused torque topic), and prints the sim's command counters (every ``commands_*`` field its
``RigDiagnostics`` has). After the window it stops the controller, waits for what is in flight,
and checks exactly that every command sent was accepted, rejected or dropped and counted
(:func:`accounting`): the floods' own counts and the controller's exit line (``published N
commands``) against the sim's intake line at its exit. Every run also prints whether the
recorder lost controller commands (:func:`recorder_commands`).

``--kill-recorder`` SIGKILLs the recorder at ``--kill-at`` s (default 30) and prints the late
share before and after from the sim's counters (the bag ends at the kill; quiet time there are
diagnostics windows of 100 periods without a peer stall from 0.2 s before), the real-time factor
before, after and per 5 s, and whether a command timeout fired (diagnostics ``command_timeout``,
the sim's log). The 1-point target is judged over all periods and, beside it, in quiet time,
one-sided: a share that falls after the kill (the rig has one process fewer) meets it.

Measurement aids: ``--record-arg`` passes recorder options (``--shm-port-queue 512 --lease 20``
is the recorder as Fast DDS's defaults had it), ``--sim-env`` / ``--sim-shm-segment-mb`` start
the sim with a Fast DDS profile, ``--sim-param NAME:=VALUE`` passes a sim parameter (e.g.
``thread_priority:=0``: the physics thread on the normal scheduler), ``--sim-probe`` runs the sim
with its physics thread instrumented (:data:`clutch_rig.bench.rigprobe.SIM_PROBE`: per period the
wake-up lateness, the work's CPU, run-queue delay and other off-CPU time, its parts, and the
executor's wake-ups; the ``probe_*`` lines), ``--keep DIR`` keeps bag, logs and records,
``--analyze DIR`` prints a kept run again.

Not a test: the numbers depend on the machine and on what else runs on it.

    scripts/bench rig [--seconds 60] [--flood] [--kill-recorder] [--live] [--sim-probe] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "ros2_ws" / "src" / "clutch_rig"))  # this checkout's helpers

from clutch_rig.bench.domain import free_domain_id  # noqa: E402
from clutch_rig.bench.peer import load_peer, start_peers, summary  # noqa: E402
from clutch_rig.bench.periods import loop_work  # noqa: E402
from clutch_rig.bench.procstat import CpuSample, machine_busy, sample, shares  # noqa: E402
from clutch_rig.bench.rigprobe import (  # noqa: E402
    DIAG_LOG,
    FLOOD,
    SIM_PROBE,
    command_latency,
    gaps,
    late_split,
    late_states,
    sim_probe_report,
)

LIB = REPO / "ros2_ws" / "install" / "clutch_rig" / "lib" / "clutch_rig"
START_SHIFT = "/clutch_rig/sim/start_shift"
#: the recorder's lines the shift waits for (clutch_rig/nodes/record.py): every rig topic has a
#: publisher, the controller's command writer among them (a controller on sim time sends its
#: first command only once the sim runs, so the demo's "first message" line cannot be waited for)
RECORDER_READY = ("rig topics matched",)
#: the controller's start-up line (clutch_rig/nodes/shift_controller.py)
CONTROLLER_READY = "2-3 shift controller"
#: the controller's exit line with its count of published commands, and its /diagnostics status
#: and key carrying the same count at 1 Hz (nodes/shift_controller.py, rig/health.py)
CONTROLLER_PUBLISHED = re.compile(r"\[shift_controller\] published (\d+) commands")
CONTROLLER_DIAG = "clutch_rig/shift_controller: commands"
CONTROLLER_COUNT_KEY = "commands published [count]"
#: the sim's exit line with its intake's final counts (nodes/sim.py ``_log_intake``)
SIM_INTAKE = re.compile(
    r"command intake: (?P<taken>\d+) taken, (?P<accepted>\d+) accepted, (?P<rejected>\d+) "
    r"rejected, (?P<dropped>\d+) dropped \(of them (?P<lost>\d+) lost in the middleware\), "
    r"(?P<unseen>\d+) published before their publisher's first taken")
PERIOD = 1e-3
#: the controller's C1 pressure oscillation: 777000 / 10001 Hz (~77.7 Hz), sampled every 1 ms no
#: value comes twice within 10.001 s (1000 f = 777 / 10001 with an odd denominator: not even
#: sin x = sin(pi - x) pairs fall on the grid), so each command is recognisable in the state
OSCILLATION_HZ = 777_000 / 10_001
#: --sim-shm-segment-mb: the sim's participant with a larger shared-memory segment
SIM_SEGMENT_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>rig_bench_shm</transport_id>
      <type>SHM</type>
      <segment_size>{size}</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>rig_bench_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="rig_bench_sim" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>rig_bench_shm</transport_id>
        <transport_id>rig_bench_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""
TARGET_QUIET_LATE_PCT = 1.0
TARGET_FLOOD_QUIET_LATE_PCT = 2.0
TARGET_LOOP_P99_MS = 0.3
TARGET_TOTAL_CPU_PCT = 100.0
TARGET_KILL_DELTA_PP = 1.0


class Proc:
    """A started process whose stderr is collected line by line."""

    def __init__(self, name: str, cmd: list[str], env: dict[str, str],
                 stdin: bool = False, stdout: bool = False) -> None:
        self.name = name
        self.p = subprocess.Popen(cmd, env=env, text=True, stderr=subprocess.PIPE,
                                  stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
                                  stdout=subprocess.PIPE if stdout else subprocess.DEVNULL)
        self.err: list[str] = []
        self.err_at: list[float] = []  # monotonic reception time of each stderr line
        self.out: list[str] = []
        threading.Thread(target=self._pump, args=(self.p.stderr, self.err, self.err_at),
                         daemon=True).start()
        if stdout:
            threading.Thread(target=self._pump, args=(self.p.stdout, self.out, []),
                             daemon=True).start()

    @staticmethod
    def _pump(stream: Any, sink: list[str], at: list[float]) -> None:
        for line in stream:
            at.append(time.monotonic())
            sink.append(line)

    def lines_until(self, t: float) -> str:
        """The stderr lines received up to monotonic time ``t``."""
        return "".join(line for line, when in zip(self.err, self.err_at, strict=False)
                       if when <= t)

    def send(self, line: str) -> None:
        assert self.p.stdin is not None
        self.p.stdin.write(line + "\n")
        self.p.stdin.flush()

    def wait_line(self, needle: str, timeout: float, stream: str = "err") -> str:
        sink = self.err if stream == "err" else self.out
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for line in list(sink):
                if needle in line:
                    return line
            if self.p.poll() is not None:
                break
            time.sleep(0.05)
        tail = "".join(self.err[-5:])
        raise SystemExit(f"rig_bench: {self.name} never printed {needle!r} "
                         f"(exit {self.p.poll()}): {tail}")

    def stop(self, sig: int = signal.SIGINT, timeout: float = 20.0) -> None:
        if self.p.poll() is None:
            self.p.send_signal(sig)
            try:
                self.p.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()


def read_bag(bag: Path, wall_offset: float) -> dict[str, Any]:
    """The commands and friction / state messages of the bag, reception times on the monotonic
    clock (``wall_offset``: realtime minus monotonic)."""
    from clutch_msgs.msg import ApplyPressureCommand, FrictionElementStates, PowertrainState
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    from clutch_rig.bag.reader import BagReadResult, iter_raw

    res = BagReadResult()
    cmd_rx, cmd_val, cmd_stamp, ctl_rx, ctl_pub, n_cmd = [], [], [], [], [], 0
    ctl_diag: list[tuple[int, int]] = []  # (publish time ns, the controller's published count)
    fr_rx, fr_val, fr_sim, st_sim, st_rx = [], [], [], [], []
    counts: dict[str, int] = {}
    c1 = None
    for _s, ch, m in iter_raw(bag, result=res):
        rx = m.log_time * 1e-9 - wall_offset
        if ch.topic == "/clutch_rig/cmd/apply_pressure":
            n_cmd += 1
            c = deserialize_message(m.data, ApplyPressureCommand)
            if c.element in ("C1", "B1"):  # the controller's (a bad flood's are not)
                ctl_rx.append(rx)
                ctl_pub.append(m.publish_time)
            if c.element == "C1":
                cmd_rx.append(rx)
                cmd_val.append(c.pressure)
                cmd_stamp.append(c.header.stamp.sec + 1e-9 * c.header.stamp.nanosec)
        elif ch.topic == "/clutch_rig/friction":
            f = deserialize_message(m.data, FrictionElementStates)
            if c1 is None:
                c1 = next((i for i, e in enumerate(f.elements) if e.name == "C1"), -1)
            fr_rx.append(rx)
            fr_sim.append(f.sim_time)
            fr_val.append(f.elements[c1].apply_pressure if c1 >= 0 else np.nan)
        elif ch.topic == "/clutch_rig/state":
            s = deserialize_message(m.data, PowertrainState)
            st_sim.append(s.sim_time)
            st_rx.append(rx)
        elif ch.topic == "/diagnostics":
            for st in deserialize_message(m.data, DiagnosticArray).status:
                if st.name == CONTROLLER_DIAG:
                    kv = {x.key: x.value for x in st.values}
                    if CONTROLLER_COUNT_KEY in kv:
                        ctl_diag.append((m.publish_time, int(kv[CONTROLLER_COUNT_KEY])))
        counts[ch.topic] = counts.get(ch.topic, 0) + 1
    a: dict[str, Any] = {k: np.asarray(v, dtype=float) for k, v in dict(
        cmd_rx=cmd_rx, cmd_val=cmd_val, cmd_stamp=cmd_stamp, ctl_rx=ctl_rx, fr_rx=fr_rx,
        fr_val=fr_val,
        fr_sim=fr_sim, st_sim=st_sim, st_rx=st_rx).items()}
    a["ctl_pub_ns"] = np.asarray(ctl_pub, dtype=np.int64)
    a["ctl_diag"] = ctl_diag
    a["pressure_commands"] = n_cmd
    a["counts"] = counts
    a["truncated"] = res.truncated or not res.complete
    return a


def accounting(flood_sent: dict[str, int], controller: int | None,
               sim_log: Path) -> dict[str, Any]:
    """The exact check of "every command accepted, rejected or dropped and counted": what the
    publishers say they sent (the floods' counts of successful publishes, the controller's exit
    line) against the sim's final intake counts (its exit line, after every publisher stopped):
    ``sent == accepted + rejected + dropped + unseen``, where ``dropped`` holds the budget's drops
    and the commands the middleware lost (sequence gaps) and ``unseen`` the commands published
    before the sim's reader had any of their publisher's (before it matched: its first sequence
    number - 1); and the sim's own identity ``taken + lost == accepted + rejected + dropped``."""
    m = SIM_INTAKE.search(sim_log.read_text()) if sim_log.exists() else None
    if m is None or controller is None:
        missing = "the sim's intake line" if m is None else "the controller's exit line"
        return {"ok": False, "text": f"cannot be checked: {missing} is missing"}
    n = {k: int(v) for k, v in m.groupdict().items()}
    sent = sum(flood_sent.values()) + controller
    arrived = n["accepted"] + n["rejected"] + n["dropped"]
    counted = arrived + n["unseen"]
    identity = n["taken"] + n["lost"] == arrived
    text = (f"sent {sent} (floods {sum(flood_sent.values())}, controller {controller}), "
            f"counted {counted} ({sent - counted:+d}) = accepted {n['accepted']} + rejected "
            f"{n['rejected']} + dropped {n['dropped']} (of them {n['lost']} lost in the "
            f"middleware) + {n['unseen']} published before the sim's reader matched; "
            f"taken {n['taken']} + lost {n['lost']} {'==' if identity else '!='} {arrived}")
    return {"ok": sent == counted and identity, "text": text, "sent": sent,
            "counted": counted, "intake": n}


def recorder_commands(b: dict[str, Any]) -> str | None:
    """Did the recorder lose controller commands? The controller's own count (its /diagnostics,
    in the bag at 1 Hz) between its first and last report against the controller commands the
    bag holds published in between (publish time = the source timestamp; the count is read
    just before its report is published, so either end may differ by a command or two)."""
    reports = b["ctl_diag"]
    if len(reports) < 2:
        return None
    (t0, k0), (t1, k1) = reports[0], reports[-1]
    pub = b["ctl_pub_ns"]
    held = int(((pub > t0) & (pub <= t1)).sum())
    return (f"{k1 - k0} published between its first and last /diagnostics ({(t1 - t0) * 1e-9:.1f}"
            f" s), {held} in the bag ({held - (k1 - k0):+d})")


def main(argv: list[str] | None = None) -> int:  # noqa: C901 - one linear run
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="measured window, s")
    ap.add_argument("--flood", action="store_true",
                    help="two extra 10 kHz command publishers (bad and good commands)")
    ap.add_argument("--flood-rate", type=float, default=10_000.0, help="Hz per flood publisher")
    ap.add_argument("--flood-torque", type=float, default=60.0,
                    help="the good flood's turbine torque [N m]")
    ap.add_argument("--kill-recorder", action="store_true", help="SIGKILL the recorder")
    ap.add_argument("--kill-at", type=float, default=30.0, help="s into the window")
    ap.add_argument("--live", action="store_true", help="also run the live viewer bridge")
    ap.add_argument("--controller-param", action="append", default=[],
                    metavar="NAME:=VALUE", help="shift_controller parameter (repeatable; "
                    "default pressure_oscillation:=2.5@77.69..., see OSCILLATION_HZ)")
    ap.add_argument("--record-arg", action="append", default=[], metavar="ARG",
                    help="extra recorder argument (repeatable), e.g. --record-arg=--shm-port-queue"
                    " --record-arg=512 for Fast DDS's default port depth")
    ap.add_argument("--sim-shm-segment-mb", type=float, default=0.0,
                    help="start the sim with a Fast DDS profile giving its participant a "
                    "shared-memory segment this large (0: none, Fast DDS's 0.5 MB); a "
                    "measurement aid: the sim then skips its own command-reader profile")
    ap.add_argument("--sim-param", action="append", default=[], metavar="NAME:=VALUE",
                    help="extra sim parameter (repeatable), e.g. thread_priority:=10")
    ap.add_argument("--sim-env", action="append", default=[], metavar="NAME=VALUE",
                    help="extra environment of the sim (repeatable), e.g. a Fast DDS profile: "
                    "FASTDDS_DEFAULT_PROFILES_FILE=... (the sim then skips its own profile)")
    ap.add_argument("--sim-probe", action="store_true",
                    help="run the sim with its physics thread instrumented (rigprobe.SIM_PROBE: "
                    "wake-up lateness, work CPU / preempted / slept, parts, executor wake-ups; "
                    "costs the loop ~10 us a period)")
    ap.add_argument("--keep", metavar="DIR", help="keep the bag and the logs in DIR")
    ap.add_argument("--analyze", metavar="DIR", help="only analyse a run kept with --keep DIR")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.analyze:
        return report(Path(args.analyze), json.loads(Path(args.analyze, "meta.json").read_text()),
                      args.json)
    if args.live and not (LIB / "live").exists():
        raise SystemExit(f"rig_bench: --live, but {LIB / 'live'} is not installed")
    env = dict(os.environ, ROS_DOMAIN_ID=str(free_domain_id()),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    ctl_params = args.controller_param or [f"pressure_oscillation:=2.5@{OSCILLATION_HZ!r}"]
    tmp_ctx = tempfile.TemporaryDirectory(prefix="rig_bench_")
    tmp = Path(args.keep) if args.keep else Path(tmp_ctx.name)
    tmp.mkdir(parents=True, exist_ok=True)
    bag = tmp / "rig.mcap"
    diag_out = tmp / "diagnostics.json"
    wall_offset = time.time() - time.monotonic()
    procs: dict[str, Proc] = {}
    extra: list[Proc] = []
    try:
        procs["record"] = Proc("record", [str(LIB / "record"), "-o", str(bag), "--overwrite",
                                          *args.record_arg], env)
        sim_env = env
        if args.sim_shm_segment_mb > 0:
            xml = tmp / "sim_fastdds.xml"
            xml.write_text(SIM_SEGMENT_PROFILE.format(size=int(args.sim_shm_segment_mb * 2**20)))
            sim_env = dict(env, FASTDDS_DEFAULT_PROFILES_FILE=str(xml))
        for item in args.sim_env:
            name, _eq, value = item.partition("=")
            sim_env = dict(sim_env, **{name: value})
        sim_exe = ([sys.executable, "-c", SIM_PROBE, str(tmp / "sim_probe.npz")]
                   if args.sim_probe else [str(LIB / "sim")])
        procs["sim"] = Proc("sim", [*sim_exe, "--ros-args", "-p", "auto_start:=false",
                                    "-p", f"duration:={args.seconds + 20}",
                                    "-p", f"period_trace:={tmp / 'periods.npz'}",
                                    *[x for p in args.sim_param for x in ("-p", p)]], sim_env)
        ctl_cmd = [str(LIB / "shift_controller"), "--ros-args"]
        for p in ctl_params:
            ctl_cmd += ["-p", p]
        procs["shift_controller"] = Proc("shift_controller", ctl_cmd, env)
        if args.live:
            procs["live"] = Proc("live", [str(LIB / "live"), "--port", "0", "--ros-args",
                                          "-r", "__ns:=/clutch_rig"], env)
        diag = Proc("diagnostics", [sys.executable, "-c", DIAG_LOG, str(diag_out),
                                    START_SHIFT, "1"], env, stdin=True, stdout=True)
        extra.append(diag)
        floods: list[Proc] = []
        if args.flood:
            for kind, value in (("bad", 1.0e5), ("good", args.flood_torque)):
                floods.append(Proc(f"flood_{kind}", [sys.executable, "-c", FLOOD, kind,
                                                     str(args.seconds), str(args.flood_rate),
                                                     str(value)], env, stdin=True,
                                   stdout=True))
            extra += floods
            for f in floods:
                f.wait_line("READY", 90, stream="out")
        for needle in RECORDER_READY:
            procs["record"].wait_line(needle, 120)
        procs["shift_controller"].wait_line(CONTROLLER_READY, 120)
        diag.send("start")
        line = diag.wait_line("STARTED", 120, stream="out")
        t_start = float(line.split()[1])
        for f in floods:
            f.send("go")
        peers = start_peers(tmp, args.seconds, PERIOD, 0.0, 0, env)
        cpu0 = {k: sample(p.p.pid) for k, p in procs.items()}
        mach0 = machine_busy()
        t_end = t_start + args.seconds
        t_kill = t_start + args.kill_at if args.kill_recorder else None
        rec_at_kill: CpuSample | None = None
        while time.monotonic() < t_end:
            if t_kill is not None and rec_at_kill is None and time.monotonic() >= t_kill:
                rec_at_kill = sample(procs["record"].p.pid)
                procs["record"].p.send_signal(signal.SIGKILL)
                t_kill = time.monotonic()
            time.sleep(0.01)
        cpu1 = {k: sample(p.p.pid, cpu0[k]) for k, p in procs.items()}
        if rec_at_kill is not None:
            cpu1["record"] = rec_at_kill
        mach1 = machine_busy()
        flood_sent = []
        for f in floods:
            flood_sent.append(json.loads(f.wait_line('"sent"', 60, stream="out")))
        ctl_published = t_ctl_stop = None
        if args.flood:  # the exact accounting: the controller's own final count, then the sim's
            t_ctl_stop = time.monotonic()  # from here on a command timeout is the bench's doing
            procs["shift_controller"].stop()
            end = time.monotonic() + 5.0  # its stderr pipe is read by a thread: let it catch up
            while (m := CONTROLLER_PUBLISHED.search("".join(procs["shift_controller"].err))) \
                    is None and time.monotonic() < end:
                time.sleep(0.05)
            ctl_published = int(m.group(1)) if m else None
        time.sleep(1.5)  # the commands still in flight reach the sim's counters
        diag.send("stop")
        diag.p.wait(timeout=30)
        for proc, _path in peers:
            proc.wait(timeout=30)
    finally:
        for name in ("sim", "shift_controller", "live", "record"):
            if name in procs:
                procs[name].stop()
        for p in extra:
            p.stop(signal.SIGTERM, 5)
        for name, proc in procs.items():
            (tmp / f"{name}.log").write_text("".join(proc.err))
    cpu: dict[str, Any] = {}
    total = 0.0
    for k in procs:
        share, threads = shares(cpu0[k], cpu1[k], t_end - t_start)
        total += share
        top = sorted(threads.items(), key=lambda kv: -kv[1])[:3]
        cpu[k] = {"pct": 100 * share, "threads": {n: round(100 * v, 1) for n, v in top}}
    if rec_at_kill is not None:
        life, _t = shares(cpu0["record"], rec_at_kill)
        cpu["record"]["pct_while_alive"] = 100 * life
    meta = {
        "t_start": t_start, "t_end": t_end, "t_kill": t_kill, "wall_offset": wall_offset,
        "processes": list(procs), "cpu": cpu, "total_cpu": total,
        "machine_busy_pct": 100 * (mach1[0] - mach0[0]) / max(1.0, mach1[1] - mach0[1]),
        "timeout_log_lines": procs["sim"].lines_until(t_end).count("no command for"),
        "flood_sent": flood_sent, "flood": args.flood, "flood_rate": args.flood_rate,
        "controller_published": ctl_published, "t_ctl_stop": t_ctl_stop,
        "kill_at": args.kill_at if args.kill_recorder else None,
        "peers": [str(path) for _proc, path in peers],
        "sim_probe": str(tmp / "sim_probe.npz") if args.sim_probe else None,
        "period_trace": str(tmp / "periods.npz"),
    }
    (tmp / "meta.json").write_text(json.dumps(meta))
    return report(tmp, meta, args.json)


def report(tmp: Path, meta: dict[str, Any], as_json: bool = False) -> int:  # noqa: C901
    """Analyse a run kept in ``tmp`` (``meta.json``, diagnostics, peers, bag) and print it."""
    rows = json.loads((tmp / "diagnostics.json").read_text())
    timelines = [load_peer(Path(p)) for p in meta["peers"]]
    t_start, t_end, t_kill = meta["t_start"], meta["t_end"], meta["t_kill"]
    wall = t_end - t_start
    wall_offset = meta["wall_offset"]
    cpu, total = meta["cpu"], meta["total_cpu"]
    flood_sent, flood = meta["flood_sent"], meta["flood"]
    bag = tmp / "rig.mcap"

    # -- late periods -----------------------------------------------------------------------
    rx = np.asarray([r["rx"] for r in rows])
    steps = np.asarray([r["steps"] for r in rows])
    misses = np.asarray([r["deadline_misses"] for r in rows])
    counted = late_split(rx, steps, misses, t_start, t_end, timelines)  # the sim's own counter
    halves = None
    if t_kill is not None:  # the bag ends at the kill: the sim's counters on both sides
        halves = (late_split(rx, steps, misses, t_start, t_kill, timelines),
                  late_split(rx, steps, misses, t_kill, t_end, timelines))

    # -- loop work ---------------------------------------------------------------------------
    in_win = [r for r in rows if t_start < r["rx"] <= t_end + 1.0]
    # the first diagnostics at or after every 10 000th period since the start: the sim's rolling
    # window (10 000 periods) then holds (nearly) only periods the previous one did not
    tenk, block = [], 0
    for r in in_win:
        if r["steps"] // 10_000 > block:
            block = r["steps"] // 10_000
            tenk.append(r)
    p99s = [1e3 * r["step_time_p99"] for r in tenk]
    p50s = [1e3 * r["step_time_p50"] for r in tenk]

    # -- commands: counters, timeout --------------------------------------------------------
    before = [r for r in rows if r["rx"] <= t_start]
    first = before[-1] if before else rows[0]
    last = rows[-1]
    # cumulative counters as deltas over the window, peaks (a "_peak" field) as they end
    counters = {k: int(last[k]) if k.endswith("_peak") else int(last[k]) - int(first[k])
                for k in last if k.startswith("commands_") and isinstance(last[k], int)}
    # with --flood the controller is stopped before the sim's final counts: not a timeout
    t_ctl_stop = meta.get("t_ctl_stop") or float("inf")
    timeout_rows = sum(1 for r in in_win if r.get("command_timeout") and r["rx"] <= t_ctl_stop)
    timeout_log = meta["timeout_log_lines"]

    # -- the bag: late states, latency, lost state messages ---------------------------------
    b = read_bag(bag, wall_offset) if bag.exists() else None
    split = counted
    if b is not None and t_kill is None:
        split = late_states(b["st_rx"], b["st_sim"], t_start, t_end, timelines)
    lat = None
    lost = lost_fr = None
    if b is not None and b["cmd_rx"].size:
        w = (b["cmd_rx"] >= t_start) & (b["cmd_rx"] <= t_end)
        lat = command_latency(b["cmd_rx"][w], b["cmd_val"][w], b["cmd_stamp"][w],
                              b["fr_rx"], b["fr_val"], b["fr_sim"])
    if b is not None:
        lost = gaps(b["st_sim"], PERIOD)
        lost_fr = gaps(b["fr_sim"], PERIOD)
    recorder_ctl = recorder_commands(b) if b is not None else None

    result: dict[str, Any] = {
        "window_s": wall,
        "processes": meta["processes"],
        "cpu_pct_of_one_core": {k: round(v["pct"], 1) for k, v in cpu.items()},
        "busiest_threads_pct": {k: v["threads"] for k, v in cpu.items()},
        "total_cpu_pct": 100 * total,
        "machine_busy_pct_of_all_cpus": meta["machine_busy_pct"],
        "sim_counted_late_periods": f"{counted.late} of {counted.periods} "
        f"({counted.late_pct:.2f} %; diagnostics deadline_misses)",
        "late_split_from": "state messages in the bag" if split is not counted
        else "diagnostics windows (100 periods, quiet: no peer stall from 0.2 s before)",
        "loop_periods": split.periods,
        "late_periods": split.late,
        "late_pct": split.late_pct,
        "late_in_machine_stalls": split.machine_late,
        "quiet_periods": split.quiet_periods,
        "late_in_quiet_time": split.quiet_late,
        "late_pct_quiet_time": split.quiet_late_pct,
        "late_runs_own_of_all" if split is not counted else "diag_windows_quiet_of_all":
        f"{split.quiet_windows}/{split.windows}",
        "loop_work_p50_ms_per_10k_periods": [round(x, 3) for x in p50s],
        "loop_work_p99_ms_per_10k_periods": [round(x, 3) for x in p99s],
        "loop_work_p99_ms_bound": max(p99s) if p99s else None,
        "command_to_state_latency_p50_ms": 1e3 * lat.pct(50) if lat else None,
        "command_to_state_latency_p99_ms": 1e3 * lat.pct(99) if lat else None,
        "command_to_state_latency_max_ms": 1e3 * float(lat.wall.max())
        if lat and lat.wall.size else None,
        "command_sim_lag_p50_ms": 1e3 * lat.pct(50, sim=True) if lat else None,
        "command_sim_lag_p99_ms": 1e3 * lat.pct(99, sim=True) if lat else None,
        "latency_commands_matched": f"{lat.matched}/{lat.distinct} distinct C1 commands"
        if lat else None,
        "command_timeout_diag_messages": timeout_rows,
        "command_timeout_log_lines": timeout_log,
        "command_counters": counters,
        "bag_truncated": b["truncated"] if b else None,
        "bag_state_missing": f"{lost.missing} of {lost.expected} in {lost.gaps} gaps, "
        f"longest {lost.longest}" if lost else None,
        "bag_friction_missing": f"{lost_fr.missing} of {lost_fr.expected} in {lost_fr.gaps} "
        f"gaps, longest {lost_fr.longest}" if lost_fr else None,
        **summary(timelines),
    }
    if halves is not None:
        a, c = halves

        def rtf(lo: float, hi: float) -> float:
            m = (rx >= lo) & (rx <= hi)
            if m.sum() < 2:
                return float("nan")
            return float(np.ptp(steps[m]) * PERIOD / np.ptp(rx[m]))

        assert t_kill is not None
        result.update({
            "real_time_factor_before_kill": rtf(t_start, t_kill),
            "real_time_factor_after_kill": rtf(t_kill, t_end),
            "real_time_factor_5s_bins": [round(rtf(t, t + 5.0), 2) for t in
                                         np.arange(t_start, t_end - 1.0, 5.0)],
            "late_pct_before_kill": a.late_pct, "late_pct_after_kill": c.late_pct,
            "late_pct_quiet_before_kill": a.quiet_late_pct,
            "late_pct_quiet_after_kill": c.quiet_late_pct,
        })
    if recorder_ctl is not None:
        result["recorder_controller_commands"] = recorder_ctl
    acct = None
    if flood:
        sent = {f["kind"]: f["sent"] for f in flood_sent}
        acct = accounting(sent, meta.get("controller_published"), tmp / "sim.log")
        result.update({
            "flood_sent": sent,
            "flood_publish_refused": {f["kind"]: f.get("failed", 0) for f in flood_sent},
            "flood_rate_hz": {f["kind"]: f["sent"] / (f["end"] - f["start"])
                                                  for f in flood_sent},
            "controller_published": meta.get("controller_published"),
            "sim_intake_final": acct.get("intake"),
            "commands_sent_total": acct.get("sent"),
            "commands_accounted": acct.get("counted"),
        })
    trace = Path(meta.get("period_trace") or tmp / "periods.npz")
    work = loop_work(trace, timelines, t_start, t_end) if trace.exists() else None
    result.update(work.report() if work else {"trace_periods": "no period trace written"})
    if meta.get("sim_probe") and Path(meta["sim_probe"]).exists():
        result.update(sim_probe_report(meta["sim_probe"], timelines, t_start,
                                       t_kill if t_kill is not None else t_end))
    if as_json:
        print(json.dumps(result, default=float))
        return 0
    floods = " + 2 x " + format(meta["flood_rate"], "g") + " Hz command floods" if flood else ""
    killed = " (recorder SIGKILLed at " + format(meta["kill_at"], "g") + " s)" if halves else ""
    print(f"rig: {', '.join(meta['processes'])} for {wall:.0f} s{floods}{killed}; "
          f"machine shared with other work (busy share is of all {os.cpu_count()} CPUs)")
    for k, v in result.items():
        print(f"  {k:38s} {v:.3f}" if isinstance(v, float) else f"  {k:38s} {v}")
    quiet_target = TARGET_FLOOD_QUIET_LATE_PCT if flood else TARGET_QUIET_LATE_PCT

    def verdict(ok: bool | None) -> str:
        return "n/a    " if ok is None else ("met    " if ok else "NOT met")

    print("targets (issue 11):")
    q = split.quiet_late_pct
    print(f"  {verdict(q == q and q <= quiet_target)} quiet time <= {quiet_target:g} % of periods "
          f"late: {q:.2f} % ({split.quiet_late}/{split.quiet_periods}; all periods "
          f"{split.late_pct:.2f} %)")
    bound = result["loop_work_p99_ms_bound"]
    q99 = work.quiet_p99_ms if work else None
    print(f"  {verdict(None if q99 is None else q99 <= TARGET_LOOP_P99_MS)} loop work p99 <= "
          f"{TARGET_LOOP_P99_MS} ms in quiet time: {q99} ms over "
          f"{work.quiet_periods if work else 0} quiet periods (all periods "
          f"{work.p99_ms if work else None} ms; largest 10k-period p99 {bound} ms)")
    print(f"  {verdict(100 * total <= TARGET_TOTAL_CPU_PCT)} total CPU <= "
          f"{TARGET_TOTAL_CPU_PCT:g} % of one core: {100 * total:.1f} %")
    if acct is not None:
        print(f"  {verdict(acct['ok'])} every command accepted, rejected or dropped and "
              f"counted: {acct['text']}")
    if halves is not None:
        a, c = halves
        # judged over all periods, and in quiet time beside it: the quiet-time split alone once
        # hid a disturbance of the rig's own making (its load made the peers late too). One-sided:
        # what is asked is that the kill does not slow the loop, and with the recorder gone the
        # rig has one process fewer, so a share that falls is no failure
        d_all = c.late_pct - a.late_pct
        print(f"  {verdict(d_all <= TARGET_KILL_DELTA_PP)} late share after the kill within "
              f"{TARGET_KILL_DELTA_PP:g} pp of before (all periods): {a.late_pct:.2f} % -> "
              f"{c.late_pct:.2f} % ({d_all:+.2f} pp); real-time factor "
              f"{result['real_time_factor_before_kill']:.2f} -> "
              f"{result['real_time_factor_after_kill']:.2f}")
        if a.quiet_periods > 0 and c.quiet_periods > 0:
            d = c.quiet_late_pct - a.quiet_late_pct
            print(f"  {verdict(d <= TARGET_KILL_DELTA_PP)} the same in quiet time: "
                  f"{a.quiet_late_pct:.2f} % -> {c.quiet_late_pct:.2f} % ({d:+.2f} pp)")
        print(f"  {verdict(timeout_rows == 0 and timeout_log == 0)} no command timeout: "
              f"{timeout_rows} diagnostics with command_timeout, {timeout_log} log lines")
    return 0


if __name__ == "__main__":
    sys.exit(main())
