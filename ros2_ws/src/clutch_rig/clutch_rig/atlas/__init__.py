"""Sweeps over the calibration space: spec, point configurations, runner, backends (process pool,
Dask), the Parquet table and the maps (``clutch-rig atlas SPEC.yaml --out DIR``, docs/atlas.md).

Kept free of heavy imports: worker processes import :mod:`clutch_rig.atlas.runner` only.
"""
