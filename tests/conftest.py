"""Suite-wide settings: under CI, property tests draw their examples deterministically, so a run
is reproducible (locally they keep exploring new examples)."""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
