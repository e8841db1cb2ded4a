"""Regenerate tests/physics/golden/golden.json: every paper case run once, reduced by summarize().

    python -m tests.physics.golden.make_golden            # refuses to overwrite an existing file
    python -m tests.physics.golden.make_golden --force    # overwrite (say why in the commit)

The golden file is the regression reference of the engine: regenerate it only for a change whose
effect on the numbers is understood and explained (docs/physics.md), never to make a test pass.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from tests.physics.golden.cases import CASES, DATA, names_to_run, summarize


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--force", action="store_true", help="overwrite an existing golden file")
    ap.add_argument("--only", nargs="*", help="case names (default: all)")
    a = ap.parse_args(argv)
    names = names_to_run(DATA, a.force, a.only)
    if names is None:
        return 2
    out: dict[str, object] = {}
    for name in names:
        t0 = time.perf_counter()
        out[name] = summarize(CASES[name].run())
        print(f"{name}: {time.perf_counter() - t0:.2f} s", file=sys.stderr)
    DATA.write_text(json.dumps({"cases": out}, indent=1, allow_nan=False) + "\n")
    print(f"wrote {DATA} ({len(out)} cases)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
