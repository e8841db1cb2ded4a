"""Benchmarks of the physics core (``python -m clutch_rig.bench.fourdof``)."""

__all__: list[str] = []
