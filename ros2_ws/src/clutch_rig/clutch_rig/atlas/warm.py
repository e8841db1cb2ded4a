"""Imported by the process pool's fork server (``set_forkserver_preload``): warms the engine's
compiled kernel once, so every worker forked from the server starts with it loaded."""

from __future__ import annotations

from .runner import warm_up

warm_up()
