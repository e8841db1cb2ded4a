"""Recorder benchmark (issues 6 and 11): the CPU the ``record`` executable costs at the rig's rates.

The recorder records all rig topics on an isolated localhost-only domain while separate publisher
processes (tests/ros/peers/rec_rig_mix.py) send it the demo rig's message mix, with the rig's QoS
and transport: a *sim* process with ``/clock`` (reliable), ``state`` and ``friction`` (sensor
data) at 1 kHz each, ``joint_states`` at ``--joint-rate`` (default 100 Hz, the sim's
``joint_states_rate`` default in params/sim.yaml), ``diagnostics`` at 10 Hz, events and
``/diagnostics``; a *controller* process with the two apply-pressure commands per 1 ms period
(reliable) and ``/diagnostics`` -- ~5 100 messages/s (``--joint-rate 1000``: ~6 000/s).

Printed per run: messages recorded of those published (per topic when any is missing); the
recorder's CPU (user + system from /proc over the publishing window) as a share of one core, per
thread (its Python main thread, Fast DDS's shared-memory receive thread, ...) and in microseconds
per recorded message; beside it the CPU share of a null 1 kHz loop on each CPU
(:mod:`clutch_rig.bench.peer`: what merely waking up every millisecond costs on this machine now)
and of the publishers; the bag's size and zstd ratio.

The machine is shared and noisy: compare recorders by ``--compare``, which runs them alternately
(``--repeat`` rounds) under the same load, and read the ranges.  A recorder is ``installed``
(the built ``lib/clutch_rig/record``), ``src`` (this checkout's source tree, no rebuild) or
``git:REV`` (the package as committed at REV, e.g. ``git:HEAD~3``), optionally followed by
recorder options (``--compare "src,src --take rclpy"``).

    python benchmarks/recorder_bench.py [--duration 20] [--joint-rate 100] [--repeat 1]
        [--recorder installed|src|git:REV] [--compare A,B] [--source mix|sim] [--json]

``--source sim`` records the real sim node alone (installed ``lib/clutch_rig/sim``, its own
rates, no controller) instead of the mix.

Run in the built ROS environment (``scripts/bench recorder``).  Not a test: nothing is asserted
but that the recorder loses nothing (exit 1 if a published message is missing).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import select
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "ros2_ws" / "src" / "clutch_rig"
sys.path.insert(0, str(SRC))  # this checkout's helpers

from clutch_rig.bench.domain import free_domain_id  # noqa: E402
from clutch_rig.bench.peer import start_peers, stop_peers  # noqa: E402
from clutch_rig.bench.procstat import CpuSample, sample, shares  # noqa: E402

LIB = REPO / "ros2_ws" / "install" / "clutch_rig" / "lib" / "clutch_rig"
MIX = REPO / "tests" / "ros" / "peers" / "rec_rig_mix.py"
RUN_FROM = ("import sys; sys.path.insert(0, sys.argv.pop(1)); "
            "from clutch_rig.nodes.record import main; sys.exit(main())")


def recorder_command(spec: str, tmp: Path) -> list[str]:
    """The command line that starts recorder ``spec`` (see the module docstring): its first
    word names the recorder, the others are passed to it (``"src --take rclpy"``)."""
    name, *extra = spec.split()
    return [*_recorder(name, tmp), *extra]


def _recorder(spec: str, tmp: Path) -> list[str]:
    if spec == "installed":
        return [str(LIB / "record")]
    if spec == "src":
        return [sys.executable, "-c", RUN_FROM, str(SRC)]
    if spec.startswith("git:"):
        rev = spec[4:]
        dest = tmp / f"git_{abs(hash(rev))}"
        if not dest.exists():
            dest.mkdir()
            archive = subprocess.run(
                ["git", "-C", str(REPO), "archive", rev, "ros2_ws/src/clutch_rig/clutch_rig"],
                check=True, capture_output=True).stdout
            subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
        return [sys.executable, "-c", RUN_FROM, str(dest / "ros2_ws" / "src" / "clutch_rig")]
    raise SystemExit(f"unknown recorder {spec!r} (installed | src | git:REV)")


def _wait_line(proc: subprocess.Popen[str], needle: str, timeout: float) -> None:
    assert proc.stdout is not None
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        ready, _, _ = select.select([proc.stdout], [], [], 0.1)
        if ready:
            line = proc.stdout.readline()
            if needle in line:
                return
            if not line:
                break
        elif proc.poll() is not None:
            break
    raise RuntimeError(f"{proc.args!r}: {needle!r} not printed within {timeout:g} s")


def _threads(a: CpuSample, b: CpuSample, wall: float) -> dict[str, float]:
    """CPU share per thread kind (thread name without its id; threads of one name summed)."""
    out: Counter[str] = Counter()
    for name, share in shares(a, b, wall)[1].items():
        out[re.sub(r"[.\d]+$", "", name.rsplit("/", 1)[0])] += share  # dds.shm.7411 -> dds.shm
    return dict(out.most_common())


def _bag_counts(bag: Path) -> tuple[dict[str, int], int]:
    from clutch_rig.bag.reader import BagReadResult, iter_raw

    res = BagReadResult()
    payload = sum(len(m.data) for _s, _c, m in iter_raw(bag, result=res))
    return dict(res.counts), payload


def _env() -> dict[str, str]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(free_domain_id()),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    return env


def _stop_recorder(rec: subprocess.Popen[str]) -> None:
    rec.send_signal(signal.SIGINT)
    _o, err = rec.communicate(timeout=120)
    if rec.returncode != 0:
        raise RuntimeError(f"recorder failed ({rec.returncode}): {err[-2000:]}")


def _start_recorder(recorder: str, tmp: Path, env: dict[str, str]
                    ) -> tuple[Path, subprocess.Popen[str]]:
    """``recorder`` writing a fresh ``tmp/bench.mcap``: the bag's path and the process."""
    bag = tmp / "bench.mcap"
    bag.unlink(missing_ok=True)
    rec = subprocess.Popen([*recorder_command(recorder, tmp), "-o", str(bag), "--quiet"],
                           env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                           text=True)
    return bag, rec


def run_mix(recorder: str, tmp: Path, duration: float, joint_rate: float) -> dict[str, Any]:
    """One run of ``recorder`` against the rig's mix for ``duration`` s."""
    env = _env()
    bag, rec = _start_recorder(recorder, tmp, env)
    common = ["--duration", str(duration), "--wait-subs", "1"]
    pubs = [subprocess.Popen([sys.executable, str(MIX), "--role", role, *common, *extra],
                             env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for role, extra in (("sim", ["--joint-rate", str(joint_rate)]),
                                ("controller", []))]
    peers: list[Any] = []
    try:
        for p in pubs:
            try:
                _wait_line(p, "PUBLISHING", 120.0)
            except RuntimeError:
                if rec.poll() is not None:
                    raise RuntimeError(f"recorder ended ({rec.returncode}): "
                                       f"{rec.communicate()[1][-2000:]}") from None
                raise
        peers = start_peers(tmp, duration)
        time.sleep(0.5)  # the first messages, the recorder's start-up work done
        r0 = sample(rec.pid)
        p0 = [sample(p.pid) for p in pubs]
        t0 = time.monotonic()
        window = max(1.0, duration - 1.5)
        time.sleep(window)
        wall = time.monotonic() - t0
        r1 = sample(rec.pid)
        p1 = [sample(p.pid) for p in pubs]
        sent: Counter[str] = Counter()
        for p in pubs:
            out, err = p.communicate(timeout=duration + 120)
            if p.returncode != 0:
                raise RuntimeError(f"publisher failed: {err[-2000:]}")
            result = json.loads([ln for ln in out.splitlines() if ln.startswith("{")][-1])
            for topic, k in result["counts"].items():
                sent[topic if topic.startswith("/") else f"/clutch_rig/{topic}"
                     if topic != "clock" else "/clock"] += k
        timelines = stop_peers(peers)
        peers = []
        _stop_recorder(rec)
    finally:
        for p in [*pubs, rec, *(q for q, _path in peers)]:
            if p.poll() is None:
                p.kill()
                p.wait()
    recorded, payload = _bag_counts(bag)
    cpu = shares(r0, r1, wall)[0]
    rate = sum(sent.values()) / duration  # messages per second into the recorder
    missing = {t: k - recorded.get(t, 0) for t, k in sent.items() if recorded.get(t, 0) < k}
    return {
        "recorder": recorder,
        "window_s": wall,
        "published": sum(sent.values()),
        "recorded": sum(recorded.get(t, 0) for t in sent),
        "missing": missing,
        "msgs_per_s": rate,
        "recorder_cpu_pct": 100.0 * cpu,
        "recorder_threads_pct": {k: 100.0 * v for k, v in _threads(r0, r1, wall).items()
                                 if v >= 0.001},
        "recorder_us_per_msg": 1e6 * cpu / rate,
        "publishers_cpu_pct": [100.0 * shares(a, b, wall)[0] for a, b in zip(p0, p1, strict=True)],
        "null_loop_cpu_pct": [100.0 * t.cpu_share for t in timelines],
        "file_mb": bag.stat().st_size / 1e6,
        "compression_ratio": payload / bag.stat().st_size,
    }


def run_sim(recorder: str, tmp: Path, duration: float) -> dict[str, Any]:
    """``recorder`` against the real sim node alone for ``duration`` simulated (= wall) s."""
    env = _env()
    bag, rec = _start_recorder(recorder, tmp, env)
    sim = subprocess.Popen(
        [str(LIB / "sim"), "--ros-args", "-p", f"duration:={duration}", "-p",
         "exit_on_finish:=true"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        text=True)
    try:
        t_end = time.monotonic() + 120
        while time.monotonic() < t_end and (not bag.exists() or bag.stat().st_size < 4096):
            time.sleep(0.05)  # the first closed chunk: the recorder is receiving
        r0, t0 = sample(rec.pid), time.monotonic()
        sim.communicate(timeout=duration + 120)
        r1 = sample(rec.pid)
        wall = time.monotonic() - t0
        _stop_recorder(rec)
    finally:
        for p in (sim, rec):
            if p.poll() is None:
                p.kill()
                p.wait()
    recorded, payload = _bag_counts(bag)
    cpu = shares(r0, r1, wall)[0]
    n = sum(recorded.values())
    return {
        "recorder": recorder, "window_s": wall, "published": None, "recorded": n,
        "missing": {}, "msgs_per_s": n / duration,
        "recorder_cpu_pct": 100.0 * cpu,
        "recorder_threads_pct": {k: 100.0 * v for k, v in _threads(r0, r1, wall).items()
                                 if v >= 0.001},
        "recorder_us_per_msg": 1e6 * cpu * duration / n if n else float("nan"),
        "publishers_cpu_pct": [], "null_loop_cpu_pct": [],
        "file_mb": bag.stat().st_size / 1e6, "compression_ratio": payload / bag.stat().st_size,
    }


def _line(r: dict[str, Any]) -> str:
    threads = ", ".join(f"{k} {v:.1f}" for k, v in list(r["recorder_threads_pct"].items())[:4])
    pubs = "/".join(f"{v:.0f}" for v in r["publishers_cpu_pct"]) or "-"
    peers = "/".join(f"{v:.1f}" for v in r["null_loop_cpu_pct"]) or "-"
    lost = f", MISSING {r['missing']}" if r["missing"] else ""
    rec = f"{r['recorded']} of {r['published']}" if r["published"] else f"{r['recorded']}"
    return (f"  {r['recorder']:<14} recorder {r['recorder_cpu_pct']:5.1f} % of a core "
            f"({r['recorder_us_per_msg']:.1f} us/msg at {r['msgs_per_s']:.0f} msgs/s; "
            f"{threads}) | null loop {peers} % | publishers {pubs} % | {rec} recorded{lost}, "
            f"{r['file_mb']:.1f} MB, zstd {r['compression_ratio']:.2f}")


def _ranges(results: list[dict[str, Any]]) -> None:
    by: dict[str, list[dict[str, Any]]] = {}
    for r in results:
        by.setdefault(r["recorder"], []).append(r)
    for name, rs in by.items():
        cpu = [r["recorder_cpu_pct"] for r in rs]
        us = [r["recorder_us_per_msg"] for r in rs]
        kinds = sorted({k for r in rs for k in r["recorder_threads_pct"]},
                       key=lambda k: -max(r["recorder_threads_pct"].get(k, 0) for r in rs))[:3]
        per = "; ".join(
            f"{k} {min(r['recorder_threads_pct'].get(k, 0) for r in rs):.1f}-"
            f"{max(r['recorder_threads_pct'].get(k, 0) for r in rs):.1f} %" for k in kinds)
        print(f"  {name:<14} {len(rs)} runs: recorder {min(cpu):.1f}-{max(cpu):.1f} % of a core, "
              f"{min(us):.1f}-{max(us):.1f} us CPU per message ({per})")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="publishing time per run [s]")
    ap.add_argument("--joint-rate", type=float, default=100.0,
                    help="joint_states rate of the mix [Hz] (default 100: the sim's "
                         "joint_states_rate default, params/sim.yaml)")
    ap.add_argument("--source", choices=("mix", "sim"), default="mix",
                    help="what publishes: the rig's mix (default) or the sim node alone")
    ap.add_argument("--recorder", default="installed", help="installed | src | git:REV")
    ap.add_argument("--compare", default="", help="comma list of recorders run alternately")
    ap.add_argument("--repeat", type=int, default=1, help="rounds (each recorder once a round)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON only")
    args = ap.parse_args(argv)
    recorders = [s for s in args.compare.split(",") if s] or [args.recorder]
    results = []
    with tempfile.TemporaryDirectory(prefix="recorder_bench_") as tmp_name:
        tmp = Path(tmp_name)
        if not args.json:
            what = (f"the rig's mix, joint_states at {args.joint_rate:g} Hz"
                    if args.source == "mix" else "the sim node alone")
            print(f"recorder benchmark: {args.duration:g} s of {what}, "
                  f"{args.repeat} round(s) of {', '.join(recorders)}; load "
                  f"{os.getloadavg()[0]:.2f}", flush=True)
        for _ in range(args.repeat):
            for spec in recorders:
                r = (run_mix(spec, tmp, args.duration, args.joint_rate) if args.source == "mix"
                     else run_sim(spec, tmp, args.duration))
                results.append(r)
                if not args.json:
                    print(_line(r), flush=True)
    if args.json:
        print(json.dumps(results, indent=2))
    elif len(results) > 1:
        print("ranges:")
        _ranges(results)
    return 1 if any(r["missing"] for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
