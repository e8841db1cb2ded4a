"""Suite-wide settings: under CI, property tests draw their examples deterministically, so a run
is reproducible (locally they keep exploring new examples)."""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

# The torque converter's solved tables (powertrain/torque_converter.py) go to a store of this test
# session, not the user's ~/.cache/clutch_rig/converter: the suite leaves no per-user state behind
# and never reads a table an earlier checkout stored. Child processes (nodes, CLI runs) inherit it.
if not os.environ.get("CLUTCH_RIG_CONVERTER_CACHE"):
    import atexit
    import shutil
    import tempfile

    _store = tempfile.mkdtemp(prefix="clutch_rig_converter_")
    os.environ["CLUTCH_RIG_CONVERTER_CACHE"] = _store
    atexit.register(shutil.rmtree, _store, True)
