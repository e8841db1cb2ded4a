"""Paper studies built on the physics core (Figs 3-6: :mod:`clutch_rig.studies.fourdof`)."""

__all__: list[str] = []
