"""How far each golden case is from exact exponentials: the golden file's own rounding error.

    python -m tests.physics.golden.conditioning            # refuses to overwrite an existing file
    python -m tests.physics.golden.conditioning --force    # overwrite (say why in the commit)
    python -m tests.physics.golden.conditioning --only at13_fig20 --print   # show, write nothing

Every case of :mod:`tests.physics.golden.cases` is run with each propagator's and each partial
step's exponential (the first block row of e^Z, Z the Van Loan matrix) computed in extended
precision: a Taylor series of e^{Z 2^-s} with ||Z 2^-s||_1 <= 0.05, then s squarings, in numpy's
long double (Moler and Van Loan, "Nineteen dubious ways to compute the exponential of a matrix,
twenty-five years later", SIAM Review 45(1), 2003, methods 1 and 3; the reference of
tests/physics/test_vanloan.py), rounded to double at the end. Everything else of the engine is
unchanged. The run is compared with the golden file (recorded with scipy's double-precision
``expm``) as test_golden.py compares: the largest event-time difference [s] and the largest
q / omega difference relative to the vector's largest magnitude.

That difference is how well a case's golden values are defined by the physics and the method at
all: a case that passes near a threshold (a slip that reaches zero with a small slope, an
undamped oscillation kept for seconds) turns the ~1e-12 rounding of an exponential of the stiff
shift into more. test_golden.py judges a case to max(1e-9, this difference): a second
double-precision exponential (another evaluation order) may move such a case by as much as the
golden's own exponentials moved it from the exact ones, and no more is allowed. The file is
written once, by this script; its numbers are the golden file's, so it changes only with it.
Takes a few minutes (the long-double products are not BLAS).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from tests.physics.golden.cases import CASES, DATA, GOLDEN_DIR, names_to_run, summarize

CONDITIONING = GOLDEN_DIR / "conditioning.json"
TAYLOR_TERMS = 25  # ||Z 2^-s||_1 <= 0.05: the tail is below 0.05^25 / 25! (~1e-58)


def extended_expm(Z: np.ndarray) -> np.ndarray:
    """e^Z by scaling, Taylor series and squaring in long double, rounded to double."""
    Zl = Z.astype(np.longdouble)
    nrm = float(np.max(np.sum(np.abs(Zl), axis=0))) if Z.size else 0.0
    s = max(0, int(np.ceil(np.log2(nrm / 0.05)))) if nrm > 0 else 0
    Zl = Zl / np.longdouble(2.0) ** s
    E = np.eye(Z.shape[0], dtype=np.longdouble)
    term = E.copy()
    for k in range(1, TAYLOR_TERMS):
        term = term @ Zl / k
        E = E + term
    for _ in range(s):
        E = E @ E
    return E.astype(float)


@contextmanager
def extended_exponentials() -> Iterator[None]:
    """Every exponential of the engine (``assembly.propagator``, ``stepmats.partial_fused``)
    computed by :func:`extended_expm` while inside; the propagator caches emptied on the way in
    and out, so that no exponential of one kind is reused by the other."""
    from clutch_rig import assembly
    from clutch_rig.physics import stepmats
    from clutch_rig.physics.expm import vanloan_matrix

    def rows(A: np.ndarray, B: np.ndarray, h: float) -> np.ndarray:
        return extended_expm(vanloan_matrix(A, B, h))[:A.shape[0]].copy()

    saved = assembly.vanloan_expm, stepmats.vanloan_expm
    assembly.clear_caches()
    assembly.vanloan_expm = stepmats.vanloan_expm = rows  # type: ignore[assignment]
    try:
        yield
    finally:
        assembly.vanloan_expm, stepmats.vanloan_expm = saved  # type: ignore[assignment]
        assembly.clear_caches()


def _rel(got: list[float], want: list[float]) -> float:
    g, w = np.asarray(got, float), np.asarray(want, float)
    if not w.size:
        return 0.0
    return float(np.max(np.abs(g - w)) / max(float(np.max(np.abs(w))), 1e-300))


def difference(got: dict[str, Any], want: dict[str, Any]) -> dict[str, Any]:
    """What test_golden.py measures between two summaries: the same event sequence or not, the
    largest event-time difference [s], q and omega relative to their vectors' magnitudes."""
    seq_g = [(e["element"], e["kind"]) for e in got["events"]]
    seq_w = [(e["element"], e["kind"]) for e in want["events"]]
    same = seq_g == seq_w
    dt = max((abs(a["time"] - b["time"]) for a, b in zip(got["events"], want["events"],
                                                         strict=False)), default=0.0)
    return {"same_sequence": same, "event_time": dt, "q": _rel(got["q"], want["q"]),
            "omega": _rel(got["omega"], want["omega"])}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--force", action="store_true", help="overwrite an existing file")
    ap.add_argument("--only", nargs="*", help="case names (default: all)")
    ap.add_argument("--print", action="store_true", help="print, write nothing")
    a = ap.parse_args(argv)
    names = names_to_run(CONDITIONING, a.force or a.print, a.only)
    if names is None:
        return 2
    golden = json.loads(DATA.read_text())["cases"]
    out: dict[str, Any] = {}
    for name in names:
        t0 = time.perf_counter()
        with extended_exponentials():
            got = json.loads(json.dumps(summarize(CASES[name].run())))
        out[name] = difference(got, golden[name])
        print(f"{name}: {out[name]} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
        if not out[name]["same_sequence"]:
            print(f"{name}: the event sequence differs with exact exponentials", file=sys.stderr)
            return 1
    if not a.print:
        CONDITIONING.write_text(json.dumps(
            {"what": "golden case vs the same engine with extended-precision exponentials "
                     "(tests/physics/golden/conditioning.py)", "cases": out}, indent=1) + "\n")
        print(f"wrote {CONDITIONING} ({len(out)} cases)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
