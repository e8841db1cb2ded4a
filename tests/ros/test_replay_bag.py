"""Replay acceptance (issue 6): the installed ``replay`` executable republishes a bag with the
recorded timing (absolute deadlines, scaled by --rate) and the recorded bytes, on the recorded
topics and QoS; a separate subscriber process records arrival times and raw bytes.

Replay and listener ask for SCHED_FIFO (``--rt-priority``; they fall back to normal scheduling
where that is not permitted): on a shared machine with CPU-bound jobs, normally scheduled
processes are woken tens of ms late, which no user-space timing loop can hide. Stalls of the
machine itself (a VM's vCPU descheduled by its host) are told apart by null-loop peers."""

from __future__ import annotations

import json
import math
import signal
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from clutch_rig.bag.reader import iter_raw
from clutch_rig.bench.peer import quiet, start_peers, stop_peers
from tests.bag.bagmaker import synthetic_stream, write_bag

from ._bag_helpers import LISTENER, REPLAY, listener_args, load_listener

pytestmark = pytest.mark.ros


def _replay_and_listen(spawn, python, tmp_path: Path, bag: Path, *extra: str):
    seen = tmp_path / "replayed.pkl"
    lst = spawn(python, LISTENER, seen, *listener_args(), "--idle", "1.5", "--max", "60",
                "--rt-priority", "10")
    rep = spawn(REPLAY, bag, "--wait-subscribers", "1", "--rt-priority", "10", *extra)
    _out, rep_err = rep.communicate(timeout=90)
    assert rep.returncode == 0, rep_err
    lst.communicate(timeout=30)
    offered = json.loads(Path(str(seen) + ".qos.json").read_text())
    # The replay offers the recorded QoS: sensor-data topics best effort, the others reliable.
    for topic, pubs in offered.items():
        want = 1 if topic in ("/clutch_rig/events", "/clutch_rig/diagnostics") else 2
        assert pubs and all(p["reliability"] == want for p in pubs), (topic, pubs)
    return load_listener(seen), rep_err


def _timing(bag: Path, got, rate: float):
    recorded = {(ch.topic, bytes(m.data)): m.log_time for _s, ch, m in iter_raw(bag)}
    assert len(recorded) == sum(1 for _ in iter_raw(bag)), "synthetic messages must be unique"
    errs = []
    for topic, rx_ns, _src, data in got:
        key = (topic, bytes(data))
        assert key in recorded, f"{topic}: replayed bytes differ from every recorded message"
        errs.append(rx_ns - recorded[key] / rate)
    e = np.asarray(errs, dtype=float)
    e -= np.median(e)
    return recorded, np.abs(e) / 1e6  # ms


@pytest.mark.parametrize("rate", [1.0, 2.0])
def test_replay_timing_and_bytes(spawn, python, tmp_path: Path, rate: float,
                                 ros_domain_env) -> None:
    """Issue 6: at rate R the replay reproduces the recorded timing within 5 ms p99, byte for
    byte. The timing is judged over the messages that arrived while null-loop peers pinned to
    every CPU (``clutch_rig.bench.peer``) were all on time: this VM's host deschedules a vCPU for
    tens of ms several times a second, which stalls every process on it and is no replay's error
    (reported: the overall p99 and the peers' lateness)."""
    bag = tmp_path / "in.mcap"
    # 2.5 s of the synthetic rig at 1 kHz with 0-400 us reception jitter (irregular timing).
    write_bag(bag, synthetic_stream(2.5, jitter_ns=400_000))
    results = []
    # Content and counts must hold on every attempt. Timing is judged when at least half of the
    # messages arrived in quiet time (up to 3 attempts: a stall-ridden window judges nothing).
    for attempt in range(3):
        run_dir = tmp_path / f"run{attempt}"
        run_dir.mkdir()
        peers = start_peers(run_dir, 120.0, env=ros_domain_env)
        got, err = _replay_and_listen(spawn, python, run_dir, bag, "--rate", str(rate))
        timelines = stop_peers(peers)
        recorded, abs_ms = _timing(bag, got, rate)
        want = Counter(t for t, _d in recorded)
        have = Counter(t for t, *_ in got)
        for topic, n in want.items():
            assert have[topic] >= 0.995 * n, (topic, have[topic], n)
            assert have[topic] <= n, f"{topic}: duplicates"
        assert have["/clutch_rig/events"] == want["/clutch_rig/events"]
        # listener stamps are the system clock, the peers' the monotonic one
        rx = np.array([g[1] for g in got], dtype=float) / 1e9 + (time.monotonic() - time.time())
        calm = quiet(rx, timelines)
        p99_all = float(np.percentile(abs_ms, 99))
        p99_calm = float(np.percentile(abs_ms[calm], 99)) if calm.any() else math.nan
        late = [round(t.late_pct(), 1) for t in timelines]
        print(f"\nrate {rate} attempt {attempt}: received {dict(have)} of {dict(want)}; "
              f"timing error p99 {p99_all:.3f} ms over all, {p99_calm:.3f} ms over the "
              f"{calm.mean():.0%} that arrived while every peer was on time (peers >1 ms late "
              f"in {late} % of their periods)\n{err}")
        # Timing is really reproduced (not everything dumped at once): arrival span ~ recorded.
        span_rec = (max(recorded.values()) - min(recorded.values())) / 1e9 / rate
        span_rx = (max(g[1] for g in got) - min(g[1] for g in got)) / 1e9
        results.append((round(p99_calm, 3), round(p99_all, 2), round(float(calm.mean()), 2)))
        if calm.mean() >= 0.5:
            assert p99_calm <= 5.0, results
            assert abs(span_rx - span_rec) < 0.02 + abs_ms.max() / 1e3, (span_rx, span_rec)
            return
    pytest.fail(f"the machine stalled through every attempt, no timing judged: (p99 quiet ms, "
                f"p99 all ms, quiet share) = {results}")


def test_replay_loop_until_sigint(spawn, python, tmp_path: Path) -> None:
    bag = tmp_path / "short.mcap"
    write_bag(bag, synthetic_stream(0.3))
    seen = tmp_path / "loop.pkl"
    lst = spawn(python, LISTENER, seen, "/clutch_rig/state=clutch_msgs/msg/PowertrainState",
                "--idle", "5", "--max", "180", "--each", "3", "--distinct", "300")
    rep = spawn(REPLAY, bag, "--loop", "--wait-subscribers", "1", "--topics", "/clutch_rig/state")
    # the listener stops once each of the bag's 300 messages came round three times (a window
    # from its own start, 4 s, could be spent mostly on the replay's start on a loaded machine)
    lst.communicate(timeout=240)
    assert rep.poll() is None, "replay --loop ended by itself"
    rep.send_signal(signal.SIGINT)
    _out, err = rep.communicate(timeout=30)
    assert rep.returncode == 0, err
    got = Counter(bytes(d) for _t, _rx, _src, d in load_listener(seen))
    assert len(got) == 300  # every message of the bag ...
    assert min(got.values()) >= 3  # ... came round at least three times
