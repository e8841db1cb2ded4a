"""Where the compiled kernel's time goes, instruction by instruction: a sampling profile
(``perf record -e cpu-clock``) of the 13-DOF nominal shift (dt 1e-4 s, events to 1e-6 s) run
again and again in this process, the samples split by compiled function -- the step loop
(``kernel.run``, everything inlined into it: inputs, guards, acceptance, recording) and the
mat-vec it calls out of line (``kernel._mv``) -- against the rest (Python, numpy, libc);
``--blocks K`` also prints the K hottest 64-byte blocks of the step loop, disassembled.

perf cannot name code that LLVM emitted at run time, so this process writes the map perf
reads for that (``/tmp/perf-PID.map``: start, size and name of each of the kernel's compiled
functions; removed at the end). A function loaded from numba's on-disk cache does not list its
parts, so the kernel is compiled here, in a fresh cache directory (~3 min; ``NUMBA_CACHE_DIR``
if you set it yourself, which must then be empty). Needs Linux ``perf`` (software events are
enough: these VMs have no hardware counters) and, for ``--blocks``, ``objdump``.

Not a test: the shares move with the machine and its load.

    python benchmarks/kernel_profile.py [--seconds 10] [--record] [--blocks 12]
"""

from __future__ import annotations

import os
import sys
import tempfile

if __name__ == "__main__" and "NUMBA_CACHE_DIR" not in os.environ:
    os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="kernel-profile-numba-")
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import collections  # noqa: E402
import ctypes  # noqa: E402
import re  # noqa: E402
import shutil  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "ros2_ws" / "src" / "clutch_rig"))

#: the largest size given to a function whose end is not known (the next function's start)
MAX_SIZE = 1 << 18


def compiled_functions(dispatchers: list[Any]) -> list[tuple[int, int, str]]:
    """(start, size, name) of every defined function in the compiled libraries of
    ``dispatchers``, by address; a size is the distance to the next function (at most
    :data:`MAX_SIZE`)."""
    found: set[tuple[int, str]] = set()
    for disp in dispatchers:
        for cres in disp.overloads.values():
            lib = cres.library
            for f in lib._final_module.functions:
                if f.is_declaration:
                    continue
                addr = lib.get_pointer_to_function(f.name)
                if addr:
                    found.add((addr, f.name))
    starts = sorted(found)
    out = []
    for i, (addr, name) in enumerate(starts):
        nxt = starts[i + 1][0] if i + 1 < len(starts) else addr + MAX_SIZE
        out.append((addr, min(nxt - addr, MAX_SIZE), name))
    return out


def short_name(mangled: str) -> str:
    """``kernel.run`` of numba's mangled ``_ZN10clutch_rig7physics6kernel3runB4v...`` (a
    wrapper keeps its prefix: ``cpython.`` / ``cfunc.``)."""
    prefix = "cfunc." if mangled.startswith("cfunc.") else ""
    m = re.search(r"(cpython)?10clutch_rig7physics6kernel(\d+)", mangled)
    if not m:
        return mangled[:40]
    n = int(m.group(2))
    tail = mangled[m.end(): m.end() + n]
    return f"{prefix}{'cpython.' if m.group(1) else ''}kernel.{tail}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="sampling time [s]")
    ap.add_argument("--frequency", type=int, default=4999, help="samples per second")
    ap.add_argument("--record", action="store_true", help="record every sample (the atlas)")
    ap.add_argument("--blocks", type=int, default=0,
                    help="print the K hottest 64-byte blocks of the step loop, disassembled")
    args = ap.parse_args(argv)
    perf = shutil.which("perf")
    if perf is None:
        print("kernel_profile: error: no perf on PATH (Debian: apt install linux-perf)",
              file=sys.stderr)
        return 2
    if args.blocks and shutil.which("objdump") is None:
        print("kernel_profile: error: --blocks needs objdump (binutils)", file=sys.stderr)
        return 2

    from clutch_rig.engine import Simulator
    from clutch_rig.physics import kernel as kn
    from clutch_rig.powertrain.shift import ShiftOptions, build_shift

    setup = build_shift(ShiftOptions(dt=1e-4, record=args.record, event_tol=1e-6))

    def shift() -> None:
        Simulator(setup.network, setup.solver).advance(2.5)

    t0 = time.perf_counter()
    shift()  # compiles (the fresh cache) and fills the model's caches
    print(f"the first shift (the kernel compiled or loaded): {time.perf_counter() - t0:.1f} s")
    funcs = compiled_functions([kn.run, kn._mv])
    if not funcs:
        print("kernel_profile: error: the kernel's functions were loaded from a cache "
              "(NUMBA_CACHE_DIR must be empty): their sizes are unknown", file=sys.stderr)
        return 2
    pid = os.getpid()
    pmap = Path(f"/tmp/perf-{pid}.map")
    pmap.write_text("".join(f"{a:x} {s:x} {short_name(n)}\n" for a, s, n in funcs))
    data = Path(tempfile.mkdtemp(prefix="kernel-profile-")) / "perf.data"
    try:
        rec = subprocess.Popen([perf, "record", "-q", "-e", "cpu-clock", "-F",
                                str(args.frequency), "-p", str(pid), "-o", str(data)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        time.sleep(0.5)  # perf attached
        runs = 0
        t_end = time.monotonic() + args.seconds
        while time.monotonic() < t_end:
            shift()
            runs += 1
        rec.send_signal(signal.SIGINT)
        _, err = rec.communicate(timeout=60)
        if rec.returncode not in (0, -signal.SIGINT) or not data.exists():
            print(f"kernel_profile: error: perf record failed: {err.decode().strip()}",
                  file=sys.stderr)
            return 2
        ips = subprocess.run([perf, "script", "-F", "ip", "-i", str(data)], check=True,
                             capture_output=True, text=True).stdout.split()
    finally:  # perf's map and its data go, whatever happened
        pmap.unlink(missing_ok=True)
        shutil.rmtree(data.parent, ignore_errors=True)
    report(funcs, [int(x, 16) for x in ips], runs, args.blocks)
    return 0


def report(funcs: list[tuple[int, int, str]], ips: list[int], runs: int, blocks: int) -> None:
    by_fn: collections.Counter[str] = collections.Counter()
    in_run: collections.Counter[int] = collections.Counter()
    run = next(((a, s) for a, s, n in funcs if short_name(n) == "kernel.run"), None)
    for ip in ips:
        for a, s, n in funcs:
            if a <= ip < a + s:
                name = short_name(n)
                by_fn[name] += 1
                if run is not None and a == run[0]:
                    in_run[ip - a] += 1
                break
        else:
            by_fn["(not the kernel: Python, numpy, libc, ...)"] += 1
    total = len(ips)
    kernel = total - by_fn["(not the kernel: Python, numpy, libc, ...)"]
    print(f"{total} samples over {runs} shifts; the kernel's compiled code {kernel} "
          f"({100 * kernel / max(total, 1):.1f} %)")
    print(f"  {'function':44s} {'all samples':>12s} {'of the kernel':>14s}")
    for name, c in by_fn.most_common():
        of_k = "" if name.startswith("(") else f"{100 * c / max(kernel, 1):13.1f}%"
        print(f"  {name:44s} {100 * c / max(total, 1):11.1f}% {of_k:>14s}")
    if blocks and run is not None:
        disassembled(run, in_run, blocks, by_fn["kernel.run"])


def disassembled(run: tuple[int, int], hist: collections.Counter[int], k: int,
                 n_run: int) -> None:
    """The ``k`` hottest 64-byte blocks of the step loop (offsets from its start), each with
    its instructions and their samples (``hist``: samples by offset; a sample lands on the
    instruction after the one that waited)."""
    addr, size = run
    with tempfile.NamedTemporaryFile(suffix=".bin") as f:
        f.write(ctypes.string_at(addr, size))
        f.flush()
        asm = subprocess.run(["objdump", "-D", "-b", "binary", "-mi386:x86-64",
                              f"--adjust-vma={addr:#x}", f.name], check=True,
                             capture_output=True, text=True).stdout.splitlines()
    lines: dict[int, str] = {}
    for line in asm:
        m = re.match(r"\s+([0-9a-f]+):\s+(?:[0-9a-f]{2} )+\s*(.*)", line)
        if m:
            lines[int(m.group(1), 16) - addr] = m.group(2).strip()
    block: collections.Counter[int] = collections.Counter()
    for off, c in hist.items():
        block[off // 64 * 64] += c
    print(f"\nthe step loop's {k} hottest 64-byte blocks (share of its {n_run} samples):")
    for off, c in sorted(block.most_common(k)):
        print(f"  +{off:#07x}  {100 * c / max(n_run, 1):5.1f}%")
        for o in sorted(x for x in lines if off <= x < off + 64):
            print(f"      {hist.get(o, 0):6d}  +{o:#07x}  {lines[o]}")


if __name__ == "__main__":
    sys.exit(main())
