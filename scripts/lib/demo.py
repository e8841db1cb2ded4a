"""The demo: sim, shift controller and recorder as separate processes, one nominal 2-3 upshift in
real time, a clean stop, then the bag analysis. Run through ``scripts/demo``.

1. start the installed ``sim`` (waiting for ~/start_shift, steady 2nd gear), ``shift_controller``
   and ``record -o OUT/rig.mcap`` on a private, localhost-only ROS domain;
2. when the recorder reports all the rig's topics matched (``all N rig topics matched``: it
   subscribes them at start, the line says each has a publisher, the controller's command writer
   among them), the controller has started, and the sim itself sees the controller and the
   recorder on its topics, call
   ``/clutch_rig/sim/start_shift``; the sim runs ``--duration`` seconds of simulated
   time in real time, then stops;
3. SIGINT to the controller and the recorder (the recorder finalizes the MCAP file);
4. ``clutch-rig analyze OUT/rig.mcap --out OUT/analysis`` and print the paths and event table.

``--live`` also starts the ``live`` node (Foxglove WebSocket server, ``ws://localhost:8765``),
prints the address and the layout to import, waits for Enter before the shift (on a terminal) and
keeps serving after it until Ctrl-C.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
LIB = REPO / "ros2_ws" / "install" / "clutch_rig" / "lib" / "clutch_rig"
LAYOUT = REPO / "ros2_ws" / "install" / "clutch_rig" / "share" / "clutch_rig" / "layouts" / \
    "clutch_rig.json"
#: the recorder's lines the shift waits for (clutch_rig/nodes/record.py)
RECORDER_READY = ("rig topics matched",)
#: the controller's start-up line (clutch_rig/nodes/shift_controller.py): it runs on sim time and
#: sends its first command only once the sim runs, so its first command cannot be waited for;
#: "rig topics matched" says the recorder's command reader has matched the controller's writer
CONTROLLER_READY = "2-3 shift controller"


def free_domain_id() -> int:
    from clutch_rig.bench.domain import free_domain_id as free

    try:
        return free()
    except RuntimeError:
        raise SystemExit("[demo] error: no free ROS domain id found") from None


def say(text: str) -> None:
    print(f"[demo] {text}", file=sys.stderr, flush=True)


def pump(proc: subprocess.Popen[str], sink: list[str], tag: str, echo: bool) -> None:
    assert proc.stderr is not None
    for line in proc.stderr:
        sink.append(line)
        if echo:
            print(f"  {tag}: {line.rstrip()}", file=sys.stderr, flush=True)


def start(cmd: list[str], env: dict[str, str], tag: str, echo: bool = True
          ) -> tuple[subprocess.Popen[str], list[str]]:
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    lines: list[str] = []
    threading.Thread(target=pump, args=(proc, lines, tag, echo), daemon=True).start()
    return proc, lines


def wait_for(pred, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return
        time.sleep(0.1)
    raise SystemExit(f"[demo] error: timed out waiting for {what}")


def call_start_shift(env: dict[str, str]) -> None:
    """Call ~/start_shift once the sim itself reports its state publisher matched by the
    controller and the recorder and its events publisher by the recorder (its diagnostics carry
    the counts: a reader seen in the graph may not be matched by the sim's writer yet)."""
    code = (
        "import rclpy, sys, time\n"
        "from clutch_msgs.msg import RigDiagnostics\n"
        "from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy\n"
        "from std_srvs.srv import Trigger\n"
        "rclpy.init(); n = rclpy.create_node('demo_starter')\n"
        "last = []\n"
        "q = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,\n"
        "               durability=DurabilityPolicy.TRANSIENT_LOCAL)\n"
        "n.create_subscription(RigDiagnostics, '/clutch_rig/diagnostics', last.append, q)\n"
        "end = time.monotonic() + 30\n"
        "ok = lambda d: d.state_subscribers >= 1 and d.event_subscribers >= 1\n"
        "while not (last and ok(last[-1])):\n"
        "    assert time.monotonic() < end, 'the sim never saw the controller and the recorder'\n"
        "    rclpy.spin_once(n, timeout_sec=0.05)\n"
        "c = n.create_client(Trigger, '/clutch_rig/sim/start_shift')\n"
        "assert c.wait_for_service(timeout_sec=20), 'start_shift service not found'\n"
        "f = c.call_async(Trigger.Request())\n"
        "rclpy.spin_until_future_complete(n, f, timeout_sec=20)\n"
        "print(f.result().message); rclpy.shutdown()\n"
    )
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=60)


def main() -> int:
    ap = argparse.ArgumentParser(description="clutch_rig demo: one nominal 2-3 upshift on ROS 2")
    ap.add_argument("--out", default=str(REPO / "out" / "demo"))
    ap.add_argument("--duration", type=float, default=2.5, help="simulated seconds")
    ap.add_argument("--live", action="store_true",
                    help="also serve the rig to Foxglove viewers (ws://localhost:PORT) and wait "
                    "for Enter before the shift starts; the viewer stays up until Ctrl-C")
    ap.add_argument("--port", type=int, default=8765, help="live view port (default 8765)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    bag = out / "rig.mcap"
    env = dict(os.environ, ROS_DOMAIN_ID=str(free_domain_id()),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")

    say(f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']} (localhost only); starting recorder, sim and "
        "shift controller")
    rec, rec_log = start([str(LIB / "record"), "-o", str(bag), "--overwrite"], env, "record")
    sim, _sim_log = start([str(LIB / "sim"), "--ros-args", "-p", "auto_start:=false",
                          "-p", f"duration:={args.duration}", "-p", "exit_on_finish:=true"],
                         env, "sim")
    ctl, ctl_log = start([str(LIB / "shift_controller")], env, "controller", echo=False)
    procs = [sim, ctl, rec]
    live = None
    if args.live:
        live, live_log = start([str(LIB / "live"), "--port", str(args.port), "--ros-args",
                                "-r", "__ns:=/clutch_rig"], env, "live")
        procs.append(live)
    try:
        wait_for(lambda: all(any(w in ln for ln in rec_log) for w in RECORDER_READY),
                 60, "the recorder to match the rig's topics")
        wait_for(lambda: any(CONTROLLER_READY in ln for ln in ctl_log), 60,
                 "the shift controller to start")
        if live is not None:
            wait_for(lambda: any("serving ws://" in ln for ln in live_log), 60,
                     "the live view to serve")
            layout = LAYOUT
            say(f"live view: open ws://localhost:{args.port} in Foxglove (Open connection > "
                f"Foxglove WebSocket), then Layouts > Import from file > {layout}")
            if sys.stdin.isatty():
                input("[demo] press Enter to start the shift ")
        say("starting the 2-3 upshift")
        t0 = time.monotonic()
        call_start_shift(env)
        sim.wait(timeout=args.duration * 20 + 60)
        say(f"sim finished after {time.monotonic() - t0:.2f} s wall time (exit {sim.returncode})")
        for p in (ctl, rec):
            p.send_signal(signal.SIGINT)
        for p in (ctl, rec):
            p.wait(timeout=30)
        if live is not None and sys.stdin.isatty():
            say("the live view stays up with the rig's last state: Ctrl-C to stop it")
            try:
                live.wait()
            except KeyboardInterrupt:
                pass
        if live is not None and live.poll() is None:
            live.send_signal(signal.SIGINT)
            live.wait(timeout=30)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    if sim.returncode != 0 or rec.returncode != 0:
        say(f"error: sim exit {sim.returncode}, recorder exit {rec.returncode}")
        return 1
    say("analysing the bag")
    analysis = out / "analysis"
    rc = subprocess.run([sys.executable, "-m", "clutch_rig.cli", "analyze", str(bag), "--out",
                         str(analysis)], env=env).returncode
    if rc != 0:
        return rc
    print(f"\nbag:      {bag} ({bag.stat().st_size / 1e6:.1f} MB)")
    print(f"analysis: {analysis}")
    for png in sorted(analysis.glob("*.png")):
        print(f"  {png}")
    for js in sorted(analysis.glob("*.json")):
        print(f"  {js}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
