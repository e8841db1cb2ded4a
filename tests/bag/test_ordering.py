"""Log-time order of the recorder's output (issue 9, item 3), without ROS.

:class:`LogTimeOrder` merges the messages a recorder takes one subscription after another; the
:class:`BagWriter` never lets a chunk hold an inversion (a late message starts a new chunk).  The
files are read back chunk by chunk with the independent ``mcap`` reader (tests/bag/integrity.py).
"""

from __future__ import annotations

import itertools
import random
from pathlib import Path

import pytest

from clutch_rig.bag.writer import BagWriter, LogTimeOrder
from tests.bag.integrity import chunk_order

MS = 1_000_000


def _writer(path: Path, **kw: object) -> tuple[BagWriter, int, int]:
    w = BagWriter(path, min_free_bytes=0, **kw)  # type: ignore[arg-type]
    a = w.add_channel("/clutch_rig/state", "clutch_msgs/msg/PowertrainState")
    b = w.add_channel("/clutch_rig/cmd/apply_pressure", "clutch_msgs/msg/ApplyPressureCommand")
    return w, a, b


def test_release_holds_back_and_orders() -> None:
    order = LogTimeOrder(holdback_ns=5 * MS)
    order.push(30 * MS, 1, 0, b"a30")
    order.push(10 * MS, 2, 0, b"b10")
    order.push(20 * MS, 1, 0, b"a20")
    order.push(10 * MS, 1, 0, b"a10")  # same log time as b10: push order decides
    # pass started at 24 ms: released up to 19 ms
    assert [d for _c, _t, _p, d in order.release(24 * MS)] == [b"b10", b"a10"]
    assert len(order) == 2
    assert [d for _c, _t, _p, d in order.release(25 * MS)] == [b"a20"]  # 20 <= 25 - 5
    assert [(c, t, d) for c, t, _p, d in order.release(None)] == [(1, 30 * MS, b"a30")]
    assert len(order) == 0
    with pytest.raises(ValueError, match="holdback"):
        LogTimeOrder(-1)


def test_per_subscription_passes_come_out_in_log_time_order(tmp_path: Path) -> None:
    """A simulated recorder: two topics (1 kHz and 2 kHz, reception jitter up to 0.4 ms) are
    taken one subscription after the other in passes every 3 ms; what a pass takes is exactly
    what was received before the subscription's turn.  Taking them in that order -- what the
    recorder did before -- writes inversions into the chunks; through LogTimeOrder there are
    none, and every message is written once."""
    rng = random.Random(9)
    received = {
        0: sorted(k * MS + rng.randrange(400_000) for k in range(3000)),
        1: sorted(k * MS // 2 + rng.randrange(400_000) for k in range(6000)),
    }
    passes = range(0, 3000 * MS + 6 * MS, 3 * MS)

    def run(path: Path, merge: bool) -> tuple[list[int], BagWriter]:
        w, a, b = _writer(path, chunk_interval=1e9)
        cids = {0: a, 1: b}
        order = LogTimeOrder(holdback_ns=2 * MS)
        taken = {0: 0, 1: 0}
        written: list[int] = []
        for start in passes:
            for topic in (0, 1):  # one subscription after the other
                turn = start + topic * MS // 2  # the second is taken 0.5 ms into the pass
                times = received[topic]
                while taken[topic] < len(times) and times[taken[topic]] <= turn:
                    t = times[taken[topic]]
                    taken[topic] += 1
                    if merge:
                        order.push(t, cids[topic], t, t.to_bytes(8, "little"))
                    else:
                        w.write(cids[topic], t, t, t.to_bytes(8, "little"))
                        written.append(t)
            if merge:
                for cid, t, pub, data in order.release(start):
                    w.write(cid, t, pub, data)
                    written.append(t)
        for cid, t, pub, data in order.release(None):
            w.write(cid, t, pub, data)
            written.append(t)
        w.close()
        return written, w

    plain, w_plain = run(tmp_path / "plain.mcap", merge=False)
    merged, w_merged = run(tmp_path / "merged.mcap", merge=True)
    every = sorted(received[0] + received[1])
    assert sorted(plain) == every and sorted(merged) == every
    # control: taken per subscription, the stream itself goes back in time ...
    assert sum(b < a for a, b in itertools.pairwise(plain)) > 100
    # ... so the writer had to cut chunks to keep each one ordered
    assert w_plain.order_breaks > 100
    # merged: one ordered stream, nothing cut early
    assert merged == every and w_merged.order_breaks == 0
    for path in (tmp_path / "plain.mcap", tmp_path / "merged.mcap"):
        chunks = chunk_order(path)
        assert sum(c.messages for c in chunks) == len(every)
        assert all(c.inversions == 0 for c in chunks), [c for c in chunks if c.inversions]


def test_late_message_starts_a_new_chunk(tmp_path: Path) -> None:
    """A message older than the open chunk's newest (one that arrived later than the hold-back)
    closes that chunk first: inversions only ever fall between chunks."""
    path = tmp_path / "late.mcap"
    w, a, b = _writer(path, chunk_interval=1e9)
    for k in range(10):
        w.write(a, (k + 10) * MS, 0, b"x")
    w.write(b, 5 * MS, 0, b"late")  # older than everything in the open chunk
    w.write(a, 20 * MS, 0, b"y")
    w.write(a, 20 * MS, 0, b"z")  # equal log times are not an inversion
    w.close()
    assert w.order_breaks == 1
    chunks = chunk_order(path)
    assert [c.messages for c in chunks] == [10, 3]
    assert all(c.inversions == 0 for c in chunks)


def test_chunk_check_can_fail(tmp_path: Path) -> None:
    """Control on the checker: a file written straight through the mcap writer with a step back
    inside one chunk is reported, with the size of the step."""
    from mcap.writer import Writer

    path = tmp_path / "bad.mcap"
    with open(path, "wb") as f:
        mw = Writer(f)
        mw.start(profile="ros2", library="test")
        sid = mw.register_schema(name="x/msg/Y", encoding="ros2msg", data=b"int32 a\n")
        cid = mw.register_channel(topic="/t", message_encoding="cdr", schema_id=sid)
        for t in (10, 30, 20, 40):
            mw.add_message(channel_id=cid, log_time=t * MS, data=b"", publish_time=0)
        mw.finish()
    chunks = chunk_order(path)
    assert [(c.messages, c.inversions, c.worst_ns) for c in chunks] == [(4, 1, 10 * MS)]
