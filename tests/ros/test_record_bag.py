"""Recorder acceptance (issue 6): the installed ``record`` executable against a synthetic rig.

Round trip (every recorded message decodes with mcap-ros2-support into exactly what was published,
counts >= 99.5 % of what an independent subscriber saw, schemas parse, rosbag2 metadata), SIGINT /
SIGTERM finalization, SIGKILL loss bound, and start-up errors for unwritable / full targets.
"""

from __future__ import annotations

import json
import math
import signal
import time
from collections import Counter
from pathlib import Path

import pytest
import yaml
from mcap_ros2._dynamic import generate_dynamic

from clutch_rig.bag import analyze
from clutch_rig.bag.qos import profiles_from_yaml
from clutch_rig.bag.reader import BagReadResult, iter_decoded, iter_raw, read_summary
from clutch_rig.bag.schema import message_definition
from tests.bag import synthetic

from ._bag_helpers import (
    LISTENER,
    PUBLISHER,
    RECORD,
    listener_args,
    load_listener,
    publisher_result,
    stop,
    wait_line,
)

pytestmark = pytest.mark.ros

FAILING_TAKE = Path(__file__).parent / "peers" / "rec_failing_take.py"
#: the recorder's log lines naming its take (nodes/record.py, Recorder.__init__)
DIRECT_LINE = "[record] taking messages through rcl_take_serialized_message (ctypes)"
RCLPY_LINE = "[record] taking messages through rclpy's take_message (--take rclpy)"
FALLBACK_LINE = "[record] warning: taking messages through rclpy ("

EXPECTED = {
    "/clutch_rig/state": synthetic.powertrain_state,
    "/clutch_rig/friction": synthetic.friction_states,
}


def _check_values(bag: Path) -> Counter[str]:
    """Decode every message; compare with what the synthetic rig published for its index."""
    counts: Counter[str] = Counter()
    events = {synthetic.event(k)["sim_time"]: synthetic.event(k) for k in range(8)}
    for channel, message, decoded in iter_decoded(bag):
        topic = channel.topic
        counts[topic] += 1
        if topic in EXPECTED:
            want = EXPECTED[topic](synthetic.index_of(decoded.sim_time))
        elif topic == "/clutch_rig/events":
            want = events[decoded.sim_time]
        elif topic == "/clutch_rig/diagnostics":
            want = synthetic.diagnostics(round(decoded.sim_time / 0.1))
        elif topic == "/diagnostics":  # the recorder's own 1 Hz report (issue 13): recorded too
            assert [s.name for s in decoded.status] == ["clutch_rig/record: bag"], decoded
            continue
        else:
            raise AssertionError(f"unexpected topic {topic}")
        assert synthetic.values_equal(want, decoded), f"{topic} #{counts[topic]}: {decoded}"
        assert message.publish_time <= message.log_time  # source stamp precedes reception
        assert message.log_time - message.publish_time < 1e9
    return counts


def test_round_trip_sigint_complete(spawn, python, tmp_path: Path) -> None:
    bag = tmp_path / "run.mcap"
    seen = tmp_path / "listener.pkl"
    rec = spawn(RECORD, "-o", bag)
    lst = spawn(python, LISTENER, seen, *listener_args(), "--idle", "2.0")
    pub = spawn(python, PUBLISHER, "--duration", "3.0", "--wait-subs", "2")
    pub_out, pub_err = pub.communicate(timeout=90)
    assert pub.returncode == 0, pub_err
    sent = publisher_result(pub_out)["counts"]
    lst.communicate(timeout=30)
    assert rec.poll() is None, rec.stderr.read() if rec.stderr else ""
    _out, err = stop(rec, signal.SIGINT)
    assert rec.returncode == 0, err
    # the default take is rcl's serialized take through ctypes, not the silent fallback
    assert DIRECT_LINE in err and FALLBACK_LINE not in err, err

    listened = Counter(t for t, *_ in load_listener(seen))
    recorded = _check_values(bag)
    print(f"\nsent {sent}\nlistener {dict(listened)}\nrecorded {dict(recorded)}")
    for name, n_sent in sent.items():
        topic = f"/clutch_rig/{name}"
        assert recorded[topic] >= 0.995 * listened[topic], (topic, recorded[topic], listened[topic])
        assert recorded[topic] >= 0.995 * n_sent, (topic, recorded[topic], n_sent)
    assert recorded["/clutch_rig/events"] == sent["events"]  # reliable: nothing may be missing

    # The file is complete: summary, statistics agreeing with the data, rosbag2 metadata.
    res = BagReadResult()
    n_raw = sum(1 for _ in iter_raw(bag, result=res))
    assert res.complete and not res.truncated and res.profile == "ros2"
    summary = read_summary(bag)
    assert summary is not None and summary.statistics.message_count == n_raw
    assert summary.statistics.chunk_count >= 3  # 3 s at <= 0.5 s per chunk
    assert all(ci.compression == "zstd" and ci.message_index_offsets
               for ci in summary.chunk_indexes)
    for sch in summary.schemas.values():  # the schemas parse, and are the full definitions
        assert generate_dynamic(sch.name, sch.data.decode())[sch.name]
        assert sch.data.decode() == message_definition(sch.name)
    for ch in summary.channels.values():
        sch = summary.schemas[ch.schema_id]
        assert ch.message_encoding == "cdr" and sch.encoding == "ros2msg"
        assert summary.statistics.channel_message_counts[ch.id] == recorded[ch.topic]
        assert ch.metadata["topic_type_hash"].startswith("RIHS01_"), ch.metadata
        profiles = profiles_from_yaml(ch.metadata["offered_qos_profiles"])
        assert len(profiles) == 1
        reliable = ch.topic in ("/clutch_rig/events", "/clutch_rig/diagnostics", "/diagnostics")
        assert profiles[0]["reliability"] == (1 if reliable else 2), (ch.topic, profiles)
    info = yaml.safe_load(res.metadata["rosbag2"]["serialized_metadata"])
    meta = info["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap" and meta["message_count"] == n_raw
    assert {t["topic_metadata"]["name"]: t["message_count"]
            for t in meta["topics_with_message_count"]} == dict(recorded)

    # The analysis works on what the recorder wrote.
    doc = analyze.analyze(bag, tmp_path / "analysis")
    assert doc["bag"]["complete"] and [p["phase"] for p in doc["phases"]] == [0, 1, 2, 3]
    lock = next(e for e in doc["events"] if e["kind"] == "LOCK")
    assert lock["element"] == "C1" and lock["sim_time"] == pytest.approx(synthetic.T_LOCK)
    assert doc["judder"][0]["dominant_frequencies"][0]["hz"] == pytest.approx(12.0, abs=0.5)
    pngs = [Path(p) for p in doc["plots"].values() if p.endswith(".png")]
    assert len(pngs) == 4 and all(p.stat().st_size > 10_000 for p in pngs)


def test_rclpy_take_and_lz4_chunks_record_the_same(spawn, python, tmp_path: Path) -> None:
    """The recorder's other take (rclpy's ``take_message`` instead of rcl's serialized take
    through ctypes) and another chunk compression: every message decodes into what was published,
    none missing beyond the round trip's bound."""
    bag = tmp_path / "alt.mcap"
    rec = spawn(RECORD, "-o", bag, "--take", "rclpy", "--compression", "lz4")
    pub = spawn(python, PUBLISHER, "--duration", "2.0", "--wait-subs", "1")
    pub_out, pub_err = pub.communicate(timeout=90)
    assert pub.returncode == 0, pub_err
    sent = publisher_result(pub_out)["counts"]
    _out, err = stop(rec, signal.SIGINT)
    assert rec.returncode == 0, err
    assert RCLPY_LINE in err and DIRECT_LINE not in err, err  # --take rclpy took effect
    recorded = _check_values(bag)
    for name, n_sent in sent.items():
        assert recorded[f"/clutch_rig/{name}"] >= 0.995 * n_sent, (name, recorded, sent)
    assert {ci.compression for ci in read_summary(bag).chunk_indexes} == {"lz4"}


def _by_payload(bag: Path) -> dict[tuple[str, bytes], tuple[int, int]]:
    """``(topic, CDR bytes) -> (log_time, publish_time)`` of every message (the synthetic rig's
    messages are all different: each carries its own sim_time)."""
    out: dict[tuple[str, bytes], tuple[int, int]] = {}
    for _schema, channel, message in iter_raw(bag):
        key = (channel.topic, bytes(message.data))
        assert key not in out, f"{channel.topic}: the same message twice"
        out[key] = (message.log_time, message.publish_time)
    return out


def test_direct_and_rclpy_take_give_the_same_messages(spawn, python, tmp_path: Path) -> None:
    """Two recorders on the same publisher, one per take (the default: rcl's serialized take
    through ctypes; ``--take rclpy``: rclpy's take_message): the messages both recorded have the
    same CDR bytes and the same publish_time (the publisher's source timestamp, one value every
    reader gets); each log_time is a reception time, at or after that source timestamp and in
    the order of the source timestamps on each topic (one publisher, one reader: received in the
    order sent). A ctypes take reading the wrong field of rmw_message_info_t, or bytes of the
    wrong length, fails one of these."""
    direct_bag, rclpy_bag = tmp_path / "direct.mcap", tmp_path / "rclpy.mcap"
    direct = spawn(RECORD, "-o", direct_bag)
    via_rclpy = spawn(RECORD, "-o", rclpy_bag, "--take", "rclpy")
    pub = spawn(python, PUBLISHER, "--duration", "2.0", "--wait-subs", "2")
    pub_out, pub_err = pub.communicate(timeout=90)
    assert pub.returncode == 0, pub_err
    sent = publisher_result(pub_out)["counts"]
    _out, err_direct = stop(direct, signal.SIGINT)
    _out, err_rclpy = stop(via_rclpy, signal.SIGINT)
    assert direct.returncode == 0 and via_rclpy.returncode == 0, (err_direct, err_rclpy)
    assert DIRECT_LINE in err_direct and FALLBACK_LINE not in err_direct, err_direct
    assert RCLPY_LINE in err_rclpy, err_rclpy

    a, b = _by_payload(direct_bag), _by_payload(rclpy_bag)
    both = a.keys() & b.keys()
    for name, n_sent in sent.items():  # nearly all of them, as in the round trip
        topic = f"/clutch_rig/{name}"
        n_both = sum(1 for t, _d in both if t == topic)
        assert n_both >= 0.995 * n_sent, (topic, n_both, n_sent)
    assert {t for t, _d in both} >= {f"/clutch_rig/{n}" for n in sent}
    for key in both:
        (log_a, pub_a), (log_b, pub_b) = a[key], b[key]
        assert pub_a == pub_b, (key[0], pub_a, pub_b)
        assert pub_a <= log_a and pub_b <= log_b, (key[0], pub_a, log_a, log_b)
    for stamps in (a, b):
        per_topic: dict[str, list[tuple[int, int]]] = {}
        for (topic, _d), (log_time, publish_time) in stamps.items():
            if topic.startswith("/clutch_rig/"):  # the rig publisher's topics
                per_topic.setdefault(topic, []).append((publish_time, log_time))
        for topic, rows in per_topic.items():
            logs = [lt for _pt, lt in sorted(rows)]
            assert logs == sorted(logs), f"{topic}: reception out of source order"


def test_failing_take_keeps_every_message_taken(spawn, python, tmp_path: Path) -> None:
    """Issue: a take failing with an rcl error (not 401 "take failed") lost the messages taken
    in that pass and everything held for log-time order. The real recorder with a fault
    injected into rcl_take_serialized_message after 1500 messages (peers/rec_failing_take.py):
    it stops by itself with one error line and exit code 3, and the finalized bag holds every
    one of the messages rcl handed over."""
    bag = tmp_path / "failed.mcap"
    rec = spawn(python, FAILING_TAKE, "1500", "-o", bag)
    pub = spawn(python, PUBLISHER, "--duration", "6.0", "--wait-subs", "1")
    out, err = rec.communicate(timeout=90)
    pub.kill()
    assert rec.returncode == 3, err
    errors = [line for line in err.splitlines() if "error" in line]
    assert errors == ["[record] error: taking a message of " + errors[0].split(" of ", 1)[1]]
    assert errors[0].endswith("failed (rcl 1)"), errors
    taken = json.loads(out.strip().splitlines()[-1])["taken"]
    assert taken == 1500
    res = BagReadResult()
    n = sum(1 for _ in iter_raw(bag, result=res))
    assert res.complete and not res.truncated, res.error
    summary = read_summary(bag)
    assert summary is not None and summary.statistics.message_count == n == taken
    assert not any(line.startswith("Traceback") for line in err.splitlines()), err


def test_sigterm_while_publishing_finalizes(spawn, python, tmp_path: Path) -> None:
    bag = tmp_path / "term.mcap"
    rec = spawn(RECORD, "-o", bag, "/clutch_rig/state", "/clutch_rig/events")
    pub = spawn(python, PUBLISHER, "--duration", "4.0", "--wait-subs", "1", "--no-friction",
                "--wait-on", "state,events")
    wait_line(pub, "PUBLISHING")
    time.sleep(2.0)  # mid-stream
    _out, err = stop(rec, signal.SIGTERM)
    assert rec.returncode == 0, err
    pub.kill()
    summary = read_summary(bag)
    assert summary is not None, "SIGTERM left no summary"
    topics = {ch.topic for ch in summary.channels.values()}
    assert topics == {"/clutch_rig/state", "/clutch_rig/events"}  # explicit list honoured
    res = BagReadResult()
    n = sum(1 for _ in iter_raw(bag, result=res))
    assert res.complete and n == summary.statistics.message_count > 500


def test_sigkill_loses_at_most_last_second(spawn, python, tmp_path: Path) -> None:
    bag = tmp_path / "killed.mcap"
    seen = tmp_path / "listener.pkl"
    rec = spawn(RECORD, "-o", bag, "/clutch_rig/state", "/clutch_rig/events")
    lst = spawn(
        python, LISTENER, seen, "/clutch_rig/state=clutch_msgs/msg/PowertrainState",
        "/clutch_rig/events=clutch_msgs/msg/StickSlipEvent:reliable", "--idle", "1.0",
    )
    pub = spawn(python, PUBLISHER, "--duration", "6.0", "--wait-subs", "2", "--no-friction",
                "--wait-on", "state,events")
    wait_line(pub, "PUBLISHING")
    time.sleep(3.6)  # >= 3 s of recording before the kill
    kill_ns = time.time_ns()
    rec.send_signal(signal.SIGKILL)
    rec.wait(timeout=10)
    pub.communicate(timeout=60)
    lst.communicate(timeout=30)

    res = BagReadResult()
    got = {}
    for channel, message, decoded in iter_decoded(bag, result=res):
        if channel.topic == "/clutch_rig/state":
            got[synthetic.index_of(decoded.sim_time)] = message.log_time
            assert synthetic.values_equal(
                synthetic.powertrain_state(synthetic.index_of(decoded.sim_time)), decoded
            )
    assert not res.complete and res.truncated, "a killed recorder cannot have written a footer"
    assert got, f"nothing readable after SIGKILL ({res.error})"
    first_ns = min(got.values())
    assert (kill_ns - first_ns) / 1e9 >= 3.0, "recorded less than 3 s before the kill"
    # Ground truth: what the independent subscriber received up to (kill - 1 s).
    seen_state = [(rx, data) for t, rx, _src, data in load_listener(seen)
                  if t == "/clutch_rig/state"]
    decoded_listener = _decode_state(bag, [d for _rx, d in seen_state])
    before = [i for (rx, _d), i in zip(seen_state, decoded_listener, strict=True)
              if first_ns <= rx <= kill_ns - 1_000_000_000]
    missing = [i for i in before if i not in got]
    lost_tail_s = (kill_ns - max(got.values())) / 1e9
    print(f"\nrecorded {len(got)} state msgs over {(max(got.values()) - first_ns) / 1e9:.2f} s; "
          f"tail lost {lost_tail_s:.3f} s; missing before kill-1s: {len(missing)}")
    assert len(before) > 2000
    assert not missing, f"{len(missing)} messages older than 1 s before the kill are missing"
    assert lost_tail_s <= 1.0 + 0.05

    # The analysis works on the crash-cut bag too.
    doc = analyze.analyze(bag, tmp_path / "analysis")
    assert doc["bag"]["truncated"] and doc["plots"]["shaft_velocities"]
    assert [p["phase"] for p in doc["phases"]][:4] == [0, 1, 2, 3]
    assert any(e["kind"] == "LOCK" for e in doc["events"])


def _decode_state(bag: Path, blobs: list[bytes]) -> list[int]:
    """Indices of listener-received PowertrainState blobs (decoded with the bag's schema)."""
    from mcap_ros2.decoder import DecoderFactory

    schema = next(s for s, ch, _m in iter_raw(bag) if ch.topic == "/clutch_rig/state")
    dec = DecoderFactory().decoder_for("cdr", schema)
    assert dec is not None
    return [synthetic.index_of(dec(b).sim_time) for b in blobs]


@pytest.mark.parametrize(
    ("target", "extra", "needle"),
    [
        ("missing_dir/x.mcap", [], "does not exist"),
        ("exists.mcap", [], "file exists"),
        ("/dev/full", [], "test write failed"),
        ("big.mcap", ["--min-free-mb", "1e12"], "free"),
    ],
)
def test_unwritable_or_full_target_fails_at_start(
    spawn, tmp_path: Path, target: str, extra: list[str], needle: str
) -> None:
    (tmp_path / "exists.mcap").write_bytes(b"x")
    path = target if target.startswith("/") else str(tmp_path / target)
    proc = spawn(RECORD, "-o", path, *extra)
    _out, err = proc.communicate(timeout=30)
    assert proc.returncode == 2, err
    assert "error" in err and needle in err, err
    if not target.startswith("/"):
        assert target != "exists.mcap" or (tmp_path / "exists.mcap").read_bytes() == b"x"


def test_comparison_can_fail() -> None:
    """Control on the comparison: NaN fields compare equal, a changed value does not."""
    a = synthetic.friction_states(1300)
    assert synthetic.values_equal(a, synthetic.friction_states(1300))
    b = synthetic.friction_states(1300)
    b["elements"][0]["slip_speed"] = math.nextafter(b["elements"][0]["slip_speed"], 1.0)
    assert not synthetic.values_equal(a, b)


def _limit_file_size() -> None:  # runs in the child before exec
    import resource

    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of being killed
    resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))


def test_disk_full_while_recording_is_a_clear_error(spawn, python, tmp_path: Path) -> None:
    """The file system refusing writes mid-run (here RLIMIT_FSIZE: EFBIG, like ENOSPC) stops
    the recorder by itself with a clear error and exit code 3; what was written stays readable."""
    bag = tmp_path / "full.mcap"
    rec = spawn(RECORD, "-o", bag, preexec_fn=_limit_file_size)
    pub = spawn(python, PUBLISHER, "--duration", "4.0", "--wait-subs", "1")
    _out, err = rec.communicate(timeout=60)
    pub.kill()
    assert rec.returncode == 3, err
    assert "error" in err and "too large" in err.lower(), err
    res = BagReadResult()
    n = sum(1 for _ in iter_decoded(bag, result=res))
    assert n > 100 and bag.stat().st_size <= 200_000


_BIND_PROBE = """
import ctypes, sys
from clutch_rig.nodes.record import _loaded
if sys.argv[1] == "rclpy":
    import rclpy  # loads librcl.so, as the recorder's process has by the time it binds
    lib = _loaded("librcl.so")
    mapped = [l.split()[-1] for l in open("/proc/self/maps") if l.rstrip().endswith("/librcl.so")]
    same = ctypes.CDLL(mapped[0], mode=ctypes.RTLD_GLOBAL)
    addr = ctypes.cast(lib.rcl_take_serialized_message, ctypes.c_void_p).value
    print("same" if addr == ctypes.cast(same.rcl_take_serialized_message,
                                         ctypes.c_void_p).value else "other")
else:
    try:
        _loaded("librcl.so")
        print("bound")
    except OSError as exc:
        print("refused", exc)
    ctypes.CDLL("librcl.so")  # loadable: a plain CDLL would have loaded a (second) copy
    print("loadable")
"""


@pytest.mark.parametrize(("mode", "want"), [
    ("rclpy", ["same"]),
    ("bare", ["refused librcl.so is not loaded in this process", "loadable"])])
def test_direct_take_binds_only_the_loaded_rcl(python, ros_domain_env, mode: str,
                                               want: list[str]) -> None:
    """DirectTake's library lookup (nodes/record.py ``_loaded``): with rclpy imported it binds
    the very copy of librcl.so rclpy loaded (same function address); without, it refuses
    (RTLD_NOLOAD), although the dynamic loader could load the library from its search path, so
    that the recorder falls back to rclpy's take instead of handing rclpy's subscription to a
    second copy of rcl."""
    import subprocess

    proc = subprocess.run([python, "-c", _BIND_PROBE, mode], env=ros_domain_env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split("\n")[:-1] == want, proc.stdout
