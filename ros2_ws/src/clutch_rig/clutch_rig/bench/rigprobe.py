"""The rig benchmark's helper processes and its analysis (``benchmarks/rig_bench.py``).

Two scripts run as their own processes (``python -c SCRIPT ...``), like the null-loop peers of
:mod:`clutch_rig.bench.peer`:

* :data:`DIAG_LOG` subscribes the sim's ``RigDiagnostics`` (10 Hz, reliable, latched) and keeps
  every message with its reception time on CLOCK_MONOTONIC, every field the message type has
  (read from the type, so counters another version of the sim adds are kept too); on the line
  ``start`` on its stdin it calls ``~/start_shift`` once the sim's diagnostics show the given
  number of state subscribers and an events subscriber (the recorder), and prints
  ``STARTED <monotonic time>``; on ``stop`` it writes the
  record as JSON and exits.
* :data:`FLOOD` publishes commands at a fixed rate (bursts paced by absolute 1 ms deadlines)
  from the line ``go`` on for a window, then prints how many it sent (and how many ``publish``
  refused: a reliable writer whose history is full of unacknowledged samples fails the call).

The analysis functions take plain arrays: :func:`late_split` splits the sim's late periods
(from its own diagnostics counters) into time the null-loop peers saw a stall in and quiet time;
:func:`command_latency` matches commands to the first state that shows them; :func:`gaps`
counts messages missing from a sequence of sim times.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .peer import PeerTimeline, quiet
from .periods import STALL_GUARD, STALL_THRESHOLD

__all__ = ["DIAG_LOG", "FLOOD", "SIM_PROBE", "GapCount", "LateSplit", "Latency", "command_latency",
           "drain_cost", "gaps", "late_split", "late_states", "sim_probe_report"]

DIAG_LOG = r'''
import json, sys, threading, time
import rclpy
from clutch_msgs.msg import RigDiagnostics
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger
out, service = sys.argv[1], sys.argv[2]
rclpy.init()
node = rclpy.create_node("rig_bench_diagnostics")
fields = [f for f in RigDiagnostics.get_fields_and_field_types() if f != "header"]
rows = []
def on_diag(m):
    row = {"rx": time.monotonic(), "stamp": m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec}
    for f in fields:
        v = getattr(m, f)
        row[f] = v if isinstance(v, (bool, int, float, str)) else str(v)
    rows.append(row)
q = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
               durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)
node.create_subscription(RigDiagnostics, "/clutch_rig/diagnostics", on_diag, q)
client = node.create_client(Trigger, service)
lines = []
def read_stdin():
    for line in sys.stdin:
        lines.append(line.strip())
threading.Thread(target=read_stdin, daemon=True).start()
phase, future = "wait", None
while "stop" not in lines:
    rclpy.spin_once(node, timeout_sec=0.02)
    if phase == "wait" and "start" in lines and rows:
        last = rows[-1]
        if (last.get("state_subscribers", 0) >= int(sys.argv[3])
                and last.get("event_subscribers", 0) >= 1 and client.service_is_ready()):
            future, phase = client.call_async(Trigger.Request()), "calling"
    elif phase == "calling" and future.done():
        print("STARTED", time.monotonic(), future.result().message, flush=True)
        phase = "started"
with open(out, "w") as fh:
    json.dump(rows, fh)
node.destroy_node()
rclpy.try_shutdown()
'''

FLOOD = r'''
import json, sys, threading, time
import rclpy
from clutch_msgs.msg import ApplyPressureCommand, TurbineTorqueCommand
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
kind, window, rate, value = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
rclpy.init()
node = rclpy.create_node(f"rig_bench_flood_{kind}")
q = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
               durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
if kind == "bad":   # an element the model does not have: rejected
    pub = node.create_publisher(ApplyPressureCommand, "/clutch_rig/cmd/apply_pressure", q)
    msg = ApplyPressureCommand(element="X9", pressure=value)
else:               # a valid turbine torque on the otherwise unused torque topic: accepted
    pub = node.create_publisher(TurbineTorqueCommand, "/clutch_rig/cmd/turbine_torque", q)
    msg = TurbineTorqueCommand(torque=value)
end = time.monotonic() + 60
while pub.get_subscription_count() < 1 and time.monotonic() < end:
    time.sleep(0.05)
print("READY", pub.get_subscription_count(), flush=True)
go = threading.Event()
def read_stdin():
    for line in sys.stdin:
        if line.strip() == "go":
            go.set()
threading.Thread(target=read_stdin, daemon=True).start()
go.wait()
burst, period = max(1, round(rate * 1e-3)), 1e-3
sent, failed, k = 0, 0, 0
t0 = time.monotonic()
t_end = t0 + window
while True:
    now = time.monotonic()
    if now >= t_end:
        break
    for _ in range(burst):
        try:
            pub.publish(msg)
            sent += 1
        except Exception:  # reliable history full of unacknowledged samples: not sent
            failed += 1
    k += 1
    delay = t0 + k * period - time.monotonic()
    if delay > 0:
        time.sleep(delay)
t1 = time.monotonic()
print(json.dumps({"kind": kind, "sent": sent, "failed": failed, "start": t0, "end": t1}),
      flush=True)
time.sleep(1.0)  # let the reliable writer deliver what it still holds
node.destroy_node()
rclpy.try_shutdown()
'''


#: ``python -c SIM_PROBE OUT.npz [sim arguments]``: the installed sim with its physics thread
#: instrumented (``scripts/bench rig --sim-probe``). Per paced loop period, on CLOCK_MONOTONIC and
#: the thread's CPU clock: how late it woke after the period's sleep (kernel wake-up and the GIL
#: taken back), the work's wall and CPU time, the run-queue delay of the thread over the work and
#: over the wait (``/proc/self/task/TID/schedstat``: time runnable but not running, i.e.
#: preempted), and the wall and CPU of its parts (command drain, the physics:
#: ``RigRuntime.advance_period`` and ``FrameWriter.write``, ``_publish``, of it the ``/clock``
#: publish, the RigDiagnostics at ``diagnostics_rate`` with the percentiles and the
#: subscription counts: in the probe's work of the period they follow, whether the sim runs
#: them before or after its sleep). Off-CPU time in the work that is not run-queue
#: delay is time the thread slept: the GIL held by another thread, or a lock in the middleware.
#: The main thread: its executor rounds that returned before their 0.1 s timeout (wake-ups with
#: work) and every thread's CPU time at the end. Costs the loop ~10 us a period (the probe's own
#: clock reads and two schedstat reads).
SIM_PROBE = r"""
import json, os, sys, threading, time
import numpy as np
out = sys.argv.pop(1)
from rclpy.executors import SingleThreadedExecutor
from clutch_rig.nodes import sim as S
from clutch_rig.nodes.intake import CommandIntake
from clutch_rig.rig.frame import FrameWriter
from clutch_rig.rig.realtime import DeadlineClock
from clutch_rig.rig.runtime import RigRuntime
COLS = ("deadline", "wake_late", "wait_rundelay", "work_wall", "work_cpu", "work_rundelay",
        "drain_wall", "drain_cpu", "step_wall", "step_cpu", "pub_wall", "pub_cpu",
        "clock_wall", "clock_cpu", "taken", "diag_wall", "diag_cpu")
C = {c: i for i, c in enumerate(COLS)}
N = 400_000
rec = np.full((N, len(COLS)), np.nan)
row = np.zeros(len(COLS))
st = {"n": 0, "fd": None, "ident": None, "t0": 0.0, "c0": 0.0, "r0": 0}
mono, tt = time.monotonic, time.thread_time
def rundelay():
    if st["fd"] is None:
        st["fd"] = os.open(f"/proc/self/task/{threading.get_native_id()}/schedstat", os.O_RDONLY)
        st["ident"] = threading.get_ident()
    return int(os.pread(st["fd"], 96, 0).split()[1]) * 1e-9
def begin():
    row[:] = 0.0
    st["t0"], st["c0"], st["r0"] = mono(), tt(), rundelay()
def timed(name, f):
    def g(*a, **k):
        t, c = mono(), tt()
        try:
            return f(*a, **k)
        finally:
            row[C[name + "_wall"]] += mono() - t
            row[C[name + "_cpu"]] += tt() - c
    return g
_restart, _wait = DeadlineClock.restart, DeadlineClock.wait
def restart(self):
    _restart(self)
    begin()
def wait(self):
    t, c, r = mono(), tt(), rundelay()
    row[C["work_wall"]], row[C["work_cpu"]] = t - st["t0"], c - st["c0"]
    row[C["work_rundelay"]] = r - st["r0"]
    d = self.next_deadline()
    missed = _wait(self)
    t1 = mono()
    row[C["deadline"]] = d
    row[C["wake_late"]] = np.nan if missed else t1 - d
    row[C["wait_rundelay"]] = rundelay() - r
    if st["n"] < N:
        rec[st["n"]] = row
        st["n"] += 1
    row[:] = 0.0
    st["t0"], st["c0"], st["r0"] = mono(), tt(), rundelay()
    return missed
DeadlineClock.restart, DeadlineClock.wait = restart, wait
_drain = CommandIntake.drain
def drain(self):
    t, c = mono(), tt()
    n = _drain(self)
    row[C["drain_wall"]] += mono() - t
    row[C["drain_cpu"]] += tt() - c
    row[C["taken"]] += n
    return n
CommandIntake.drain = drain
# the period's physics: its steps and the state's messages written from the kernel state
RigRuntime.advance_period = timed("step", RigRuntime.advance_period)
FrameWriter.write = timed("step", FrameWriter.write)
S.SimNode._publish = timed("pub", S.SimNode._publish)
S.SimNode._publish_diagnostics = timed("diag", S.SimNode._publish_diagnostics)
class TimedClock:  # the sim publishes /clock through the publisher's rcl handle
    def __init__(self, handle):
        self._h = handle
    def __enter__(self):
        return self._h.__enter__()
    def __exit__(self, *exc):
        return self._h.__exit__(*exc)
    def publish_raw(self, data):
        t, c = mono(), tt()
        try:
            return self._h.publish_raw(data)
        finally:
            row[C["clock_wall"]] += mono() - t
            row[C["clock_cpu"]] += tt() - c
    def __getattr__(self, name):
        return getattr(self._h, name)
_init = S.SimNode.__init__
def init(self, *a, **k):
    _init(self, *a, **k)
    pubs = self._raw_pubs  # the loop reads them every period: timed from the next one on
    self._raw_pubs = (TimedClock(pubs[0]), *pubs[1:])
S.SimNode.__init__ = init
spins = {"calls": 0, "early": 0}
_spin = SingleThreadedExecutor.spin_once
def spin_once(self, timeout_sec=None):
    t = mono()
    try:
        return _spin(self, timeout_sec)
    finally:
        spins["calls"] += 1
        spins["early"] += (timeout_sec is not None and mono() - t < 0.9 * timeout_sec)
SingleThreadedExecutor.spin_once = spin_once
t_start = mono()
_stop = S.SimNode.stop
def stop(self):
    _stop(self)
    tick = os.sysconf("SC_CLK_TCK")
    threads = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/stat") as fh:
                f = fh.read()
        except OSError:
            continue
        name = f[f.index("(") + 1:f.rindex(")")]
        u, s = (int(x) for x in f[f.rindex(")") + 2:].split()[11:13])
        threads[f"{name}/{tid}"] = (u + s) / tick
    np.savez(out, rec=rec[:st["n"]], cols=np.asarray(COLS),
             meta=json.dumps({"spins": spins, "wall": mono() - t_start, "threads": threads}))
S.SimNode.stop = stop
sys.argv[0] = "sim"
S.main()
"""

@dataclass(frozen=True)
class LateSplit:
    """Loop periods and late periods (deadline misses) over diagnostics windows."""

    periods: int
    late: int
    quiet_periods: int
    quiet_late: int
    windows: int
    quiet_windows: int

    @property
    def late_pct(self) -> float:
        return 100.0 * self.late / self.periods if self.periods else float("nan")

    @property
    def quiet_late_pct(self) -> float:
        return 100.0 * self.quiet_late / self.quiet_periods if self.quiet_periods else float("nan")

    @property
    def machine_late(self) -> int:
        return self.late - self.quiet_late


def late_split(rx: np.ndarray, steps: np.ndarray, misses: np.ndarray, t0: float, t1: float,
               peers: Sequence[PeerTimeline], lookback: float = 0.2,
               grid: float = 1e-3) -> LateSplit:
    """Late periods of the sim between monotonic times ``t0`` and ``t1``, from its diagnostics
    (reception time ``rx``, cumulative ``steps`` and ``misses``).

    Each pair of consecutive diagnostics is a window of loop periods. It is *quiet* when no
    peer saw a stall (:func:`clutch_rig.bench.peer.quiet` on a ``grid``) from ``lookback`` s
    before it to its end: after a stall the loop works off its backlog back to back and those
    periods count as late too (a 140 ms stall, the worst seen here, is worked off in well under
    0.2 s by a loop that needs less than half its period). Late periods in quiet windows are
    the node's own; a loop that cannot keep up at all is late in quiet windows too."""
    rx, steps, misses = (np.asarray(a, dtype=float) for a in (rx, steps, misses))
    keep = np.flatnonzero(np.diff(steps) > 0) + 1  # windows in which the loop ran
    keep = keep[(rx[keep] > t0) & (rx[keep] <= t1) & (rx[keep - 1] >= t0 - 0.2)]
    n = keep.size
    dsteps = (steps[keep] - steps[keep - 1]).astype(np.int64)
    dmiss = (misses[keep] - misses[keep - 1]).astype(np.int64)
    calm = np.zeros(n, dtype=bool)
    for i, k in enumerate(keep):
        times = np.arange(rx[k - 1] - lookback, rx[k] + grid, grid)
        calm[i] = bool(quiet(times, peers).all())
    return LateSplit(int(dsteps.sum()), int(dmiss.sum()), int(dsteps[calm].sum()),
                     int(dmiss[calm].sum()), n, int(calm.sum()))


def _stall_time(peers: Sequence[PeerTimeline], threshold: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """(t, covered): the time some peer was stalled up to each ``t`` (piecewise linear), from
    the union of the peers' late wake-ups (a wake-up late by L: stalled over [deadline,
    deadline + L])."""
    starts, ends = [], []
    for p in peers:
        bad = p.late > threshold
        starts.append(p.deadlines[bad])
        ends.append(p.deadlines[bad] + p.late[bad])
    a, b = np.concatenate(starts or [np.zeros(0)]), np.concatenate(ends or [np.zeros(0)])
    if a.size == 0:
        return np.zeros(2), np.zeros(2)
    order = np.argsort(a)
    a, b = a[order], np.maximum.accumulate(b[order])
    new = np.r_[True, a[1:] > b[:-1]]  # merge overlapping intervals
    ms, me = a[new], np.r_[b[np.flatnonzero(new)[1:] - 1], b[-1]]
    t = np.column_stack([ms, me]).ravel()
    covered = np.column_stack([np.r_[0.0, np.cumsum(me - ms)[:-1]], np.cumsum(me - ms)]).ravel()
    return t, covered


def late_states(rx: np.ndarray, sim_t: np.ndarray, t0: float, t1: float,
                peers: Sequence[PeerTimeline], threshold: float = 1e-3,
                guard: float = 5e-3) -> LateSplit:
    """Late periods from the state messages themselves (one per period): reception time ``rx``
    (monotonic, one observer) against the time the period's sim time ``sim_t`` is due, as in
    ``scripts/bench sim``. The due time is sim time plus a constant offset: the 0.1th
    percentile of ``rx - sim_t`` (a period published on time, fastest delivery). A state more
    than ``threshold`` late is a late period.

    After a stall the loop works off the backlog back to back, so a stall leaves a run of late
    states behind it. A late state is the machine's when its lateness is no more than the time
    the peers saw the machine stalled (union over the CPUs) from ``guard`` before its run of
    late states began up to it, plus ``threshold``; otherwise it is the node's own (a loop that
    cannot keep up falls behind by more than the machine took from it). ``quiet_periods`` are
    the periods except the machine's late ones, ``quiet_late`` the node's own late periods;
    ``windows`` / ``quiet_windows`` count the runs of late states and those with a state of the
    node's own."""
    rx, sim_t = np.asarray(rx, dtype=float), np.asarray(sim_t, dtype=float)
    keep = (rx >= t0) & (rx <= t1) & (sim_t > 0)
    rx, sim_t = rx[keep], sim_t[keep]
    _u, first = np.unique(sim_t, return_index=True)  # a sim time once (finished: repeated)
    rx, sim_t = rx[first], sim_t[first]
    if rx.size == 0:
        return LateSplit(0, 0, 0, 0, 0, 0)
    offset = rx - sim_t
    lateness = offset - np.percentile(offset, 0.1)
    late = lateness > threshold
    t_cov, cov = _stall_time(peers, threshold)
    covered = np.interp(rx, t_cov, cov)
    own = np.zeros_like(late)
    edges = np.flatnonzero(np.diff(np.r_[0, late.astype(np.int8), 0]))
    own_runs = 0
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        since = covered[a:b] - np.interp(rx[a] - lateness[a] - guard, t_cov, cov)
        own[a:b] = lateness[a:b] > since + threshold
        own_runs += int(own[a:b].any())
    machine = late & ~own
    return LateSplit(int(rx.size), int(late.sum()), int((~machine).sum()), int(own.sum()),
                     int(edges.size // 2), own_runs)


@dataclass(frozen=True)
class Latency:
    """Command-to-state latency: wall seconds from a command's reception to the reception of the
    first state message showing it (both at the same observer), and the sim-time lag."""

    wall: np.ndarray
    sim_lag: np.ndarray
    commands: int
    distinct: int
    matched: int

    def pct(self, q: float, sim: bool = False) -> float:
        data = self.sim_lag if sim else self.wall
        return float(np.percentile(data, q)) if data.size else float("nan")


def command_latency(cmd_rx: np.ndarray, cmd_value: np.ndarray, cmd_stamp: np.ndarray,
                    st_rx: np.ndarray, st_value: np.ndarray, st_sim: np.ndarray,
                    before: float = 0.5, after: float = 2.0, rtol: float = 1e-9,
                    atol: float = 1.0) -> Latency:
    """Match each command whose value differs from the previous command's to the first state
    message (in reception order, from ``before`` s before the command to ``after`` s after it,
    and later in sim time than the state the command answers, its stamp) carrying that value.
    Values must not repeat within that window. A sinusoid repeats its values twice per cycle
    (sin x = sin(pi - x)): sampled every 1 ms at f = 1000 p / q Hz with q odd (e.g. 777000 / 10001
    Hz) no two samples of one period of q ms are equal, and none repeats within q ms. Commands
    never seen (the sim applies only the newest command per physics step) are left out of the
    percentiles and counted as ``distinct - matched``."""
    cmd_rx, cmd_value, cmd_stamp = (np.asarray(a, dtype=float) for a in
                                    (cmd_rx, cmd_value, cmd_stamp))
    st_rx, st_value, st_sim = (np.asarray(a, dtype=float) for a in (st_rx, st_value, st_sim))
    order = np.argsort(st_rx, kind="stable")
    st_rx, st_value, st_sim = st_rx[order], st_value[order], st_sim[order]
    prev = np.r_[np.nan, cmd_value[:-1]]
    distinct = ~np.isclose(cmd_value, prev, rtol=rtol, atol=atol) & (np.abs(cmd_value) > atol)
    lo = np.searchsorted(st_rx, cmd_rx - before, side="left")
    hi = np.searchsorted(st_rx, cmd_rx + after, side="right")
    wall, lag = [], []
    for i in np.flatnonzero(distinct):
        a, b = int(lo[i]), int(hi[i])
        if a >= b:
            continue
        hit = np.flatnonzero((np.abs(st_value[a:b] - cmd_value[i])
                              <= rtol * abs(cmd_value[i])) & (st_sim[a:b] > cmd_stamp[i]))
        if hit.size:
            j = a + int(hit[0])
            wall.append(st_rx[j] - cmd_rx[i])
            lag.append(st_sim[j] - cmd_stamp[i])
    return Latency(np.asarray(wall), np.asarray(lag), int(cmd_value.size), int(distinct.sum()),
                   len(wall))


@dataclass(frozen=True)
class GapCount:
    """Messages missing from a sequence of sim times (period ``period``)."""

    received: int
    expected: int
    missing: int
    gaps: int
    longest: int


def gaps(sim_times: np.ndarray, period: float) -> GapCount:
    """Missing messages between the first and last distinct positive sim time (a sim waiting
    for its start or finished publishes one sim time repeatedly; those repeats are dropped)."""
    t = np.unique(np.asarray(sim_times, dtype=float))
    t = t[t > 0]
    if t.size < 2:
        return GapCount(int(t.size), int(t.size), 0, 0, 0)
    steps = np.rint(np.diff(t) / period).astype(np.int64)
    missing = np.clip(steps - 1, 0, None)
    return GapCount(int(t.size), int(steps.sum()) + 1, int(missing.sum()),
                    int((missing > 0).sum()), int(missing.max()))


def _pct(x: np.ndarray, q: float) -> float:
    x = x[np.isfinite(x)]
    return round(1e3 * float(np.percentile(x, q)), 3) if x.size else float("nan")


def _when(x: np.ndarray) -> np.ndarray:
    """The periods in which a part ran (its time > 0), the others NaN (left out of the
    percentiles): the diagnostics run in one period of ``diagnostics_rate``."""
    return np.where(x > 0, x, np.nan)


def drain_cost(drain_cpu: np.ndarray, taken: np.ndarray) -> dict[str, object]:
    """The command drain's CPU per period against the commands it took: percentiles of the
    commands taken per period and of the drain's CPU in the periods that took any, the CPU per
    command taken (all of the drain's CPU in those periods over all their commands), and a
    least-squares line ``cpu = fixed + per_command * taken`` over them (us)."""
    cpu, n = np.asarray(drain_cpu, dtype=float), np.asarray(taken, dtype=float)
    ok = np.isfinite(cpu) & np.isfinite(n)
    cpu, n = cpu[ok], n[ok]
    some = n > 0
    out: dict[str, object] = {
        "probe_drain_periods_with_commands": f"{int(some.sum())} of {n.size}",
        "probe_drain_taken_per_period_p50_p99": (
            (float(np.percentile(n, 50)), float(np.percentile(n, 99))) if n.size else None),
        "probe_drain_cpu_with_commands_p50_p99_ms": (_pct(cpu[some], 50), _pct(cpu[some], 99)),
        "probe_drain_cpu_without_commands_p50_p99_ms": (_pct(cpu[~some], 50),
                                                        _pct(cpu[~some], 99)),
    }
    if some.sum() >= 2:
        out["probe_drain_cpu_per_command_us"] = round(1e6 * cpu[some].sum() / n[some].sum(), 2)
        if np.ptp(n[some]) > 0:
            slope, fixed = np.polyfit(n[some], cpu[some], 1)
            out["probe_drain_fit_fixed_us_per_command_us"] = (round(1e6 * float(fixed), 1),
                                                              round(1e6 * float(slope), 2))
    return out


def sim_probe_report(path: str, peers: Sequence[PeerTimeline], t0: float, t1: float,
                     threshold: float = STALL_THRESHOLD) -> dict[str, object]:
    """What :data:`SIM_PROBE` recorded over the periods due in [t0, t1] (monotonic): ms
    percentiles of each column, the periods whose work took more than ``threshold`` split into
    CPU, run-queue delay (preempted) and other off-CPU time (slept: the GIL or a lock), and how
    many of them a peer saw a stall (> ``threshold`` late) near; the main thread's executor
    wake-ups per second and every thread's CPU share."""
    import json

    z = np.load(path)
    cols = [str(c) for c in z["cols"]]
    rec = z["rec"]
    meta = json.loads(str(z["meta"]))
    col = {c: rec[:, i] for i, c in enumerate(cols)}
    keep = (col["deadline"] >= t0) & (col["deadline"] <= t1)
    col = {c: v[keep] for c, v in col.items()}
    n = int(keep.sum())
    wall, cpu, rq = col["work_wall"], col["work_cpu"], col["work_rundelay"]
    off = wall - cpu - rq
    out: dict[str, object] = {"probe_periods": n}
    for name, x in (("work_wall", wall), ("work_cpu", cpu), ("work_rundelay", rq),
                    ("work_slept", off), ("wake_late", col["wake_late"]),
                    ("wake_rundelay", col["wait_rundelay"]),
                    ("drain_wall", col["drain_wall"]), ("drain_cpu", col["drain_cpu"]),
                    ("step_wall", col["step_wall"]), ("step_cpu", col["step_cpu"]),
                    ("publish_wall", col["pub_wall"]), ("publish_cpu", col["pub_cpu"]),
                    ("clock_publish_wall", col["clock_wall"]),
                    ("clock_publish_cpu", col["clock_cpu"]),
                    ("work_wall_without_diagnostics", wall - np.nan_to_num(col.get(
                        "diag_wall", np.zeros(n)))),
                    ("diagnostics_wall", _when(col.get("diag_wall", np.zeros(n)))),
                    ("diagnostics_cpu", _when(col.get("diag_cpu", np.zeros(n))))):
        out[f"probe_{name}_p50_p99_ms"] = (_pct(x, 50), _pct(x, 99))
    out.update(drain_cost(col["drain_cpu"], col["taken"]))
    quiet_ = quiet(col["deadline"], peers, threshold=threshold, guard=STALL_GUARD) if peers else (
        np.ones(n, dtype=bool))
    tail = wall > threshold
    tw = float(wall[tail].sum()) or float("nan")
    out["probe_work_over_threshold"] = (
        f"{int(tail.sum())} periods > {1e3 * threshold:g} ms ({100 * tail.mean():.2f} %), "
        f"{int((tail & ~quiet_).sum())} of them near a peer stall; their time: "
        f"CPU {100 * cpu[tail].sum() / tw:.0f} %, preempted {100 * rq[tail].sum() / tw:.0f} %, "
        f"slept {100 * off[tail].sum() / tw:.0f} %")
    qw = wall[quiet_]
    out["probe_quiet_work_wall_p99_ms"] = _pct(qw, 99)
    out["probe_quiet_work_cpu_p99_ms"] = _pct(cpu[quiet_], 99)
    out["probe_quiet_periods"] = int(quiet_.sum())
    sec = meta["wall"]
    out["probe_executor_wakeups_per_s"] = round(meta["spins"]["early"] / sec, 1)
    out["probe_thread_cpu_pct_since_start"] = {k: round(100 * v / sec, 1) for k, v in sorted(
        meta["threads"].items(), key=lambda kv: -kv[1])[:5]}
    return out
