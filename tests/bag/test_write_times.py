"""Times MCAP cannot hold (the specification, mcap.dev/spec, "Message": ``log_time`` and
``publish_time`` are uint64 nanoseconds): a negative one or one >= 2**64 is refused with one
clear :class:`RecorderWriteError`, the valid messages of the same batch are written, and the
bag still finalizes and reads back complete with the independent ``mcap`` reader. Before the
fix ``BagWriter.write(c, -5, 0, b'x')`` never returned (an empty chunk accepted nothing, the
batch loop retried forever) and ``-1`` or ``2**64`` raised ``struct.error``."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader

from clutch_rig.bag.mcap_file import McapFile
from clutch_rig.bag.writer import BagWriter
from clutch_rig.errors import BagError, RecorderWriteError

T0 = 10**18  # a 2001 epoch time in ns, like the rig's receive stamps


def _writer(path: Path) -> tuple[BagWriter, int]:
    w = BagWriter(path, min_free_bytes=0, chunk_interval=1e9)
    return w, w.add_channel("/clock", "rosgraph_msgs/msg/Clock")


def _read(path: Path) -> list[tuple[int, int, bytes]]:
    with path.open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_summary() is not None
        return [(m.log_time, m.publish_time, m.data)
                for _s, _c, m in reader.iter_messages(log_time_order=False)]


@pytest.mark.parametrize(("log_time", "publish_time"), [
    (-5, 0), (-1, 0), (1 << 64, 0), (0, -1), (0, 1 << 64), (T0, -T0)])
def test_out_of_range_time_is_one_clear_error(tmp_path: Path, log_time: int,
                                              publish_time: int) -> None:
    path = tmp_path / "bad.mcap"
    w, cid = _writer(path)
    w.write(cid, T0, T0 - 1, b"before")
    with pytest.raises(RecorderWriteError) as err:
        w.write(cid, log_time, publish_time, b"x")  # returned never / struct.error before
    text = str(err.value)
    assert "\n" not in text and "outside 0..2**64-1" in text, text
    assert isinstance(err.value, BagError)
    w.write(cid, T0 + 1, T0, b"after")  # the writer goes on
    w.close()
    assert _read(path) == [(T0, T0 - 1, b"before"), (T0 + 1, T0, b"after")]


def test_valid_messages_of_a_bad_batch_are_written(tmp_path: Path) -> None:
    path = tmp_path / "mixed.mcap"
    w, cid = _writer(path)
    batch = [(cid, T0 + k, T0, bytes([k])) for k in range(10)]
    batch[4] = (cid, -5, T0, b"bad")
    batch[7] = (cid, 1 << 64, T0, b"bad")
    with pytest.raises(RecorderWriteError, match="2 message"):
        w.write_batch(batch)
    w.close()
    assert [d for _l, _p, d in _read(path)] == [bytes([k]) for k in range(10) if k not in (4, 7)]


def test_boundary_times_are_written(tmp_path: Path) -> None:
    """0 and 2**64 - 1 are the uint64 bounds: both are valid MCAP times."""
    path = tmp_path / "edge.mcap"
    w, cid = _writer(path)
    w.write(cid, 0, (1 << 64) - 1, b"a")
    w.write(cid, (1 << 64) - 1, 0, b"b")
    w.close()
    assert _read(path) == [(0, (1 << 64) - 1, b"a"), ((1 << 64) - 1, 0, b"b")]


def test_empty_chunk_refusing_a_message_raises(tmp_path: Path) -> None:
    """McapFile itself: an empty chunk that accepts nothing raises instead of returning 0 (which
    made its caller, closing the chunk and retrying, loop for ever)."""
    with (tmp_path / "raw.mcap").open("wb") as out:
        m = McapFile(out, "none")
        m.start("ros2", "test")
        m.add_schema("s", "ros2msg", b"")
        cid = m.add_channel("/t", "cdr", 1, {})
        with pytest.raises(ValueError, match="not a uint64"):
            m.add_messages([(cid, -5, 0, b"x")])
        assert m.add_messages([(cid, 5, 0, b"x")]) == 1
        assert m.add_messages([(cid, 4, 0, b"x")]) == 0  # goes back: the caller closes the chunk
