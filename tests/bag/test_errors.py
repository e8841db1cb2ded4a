"""The bag errors are in the one error hierarchy (clutch_rig/errors.py, issue 10): each is a
BagError and a ClutchRigError, keeps its builtin base, and is the same class wherever imported."""

from __future__ import annotations

from pathlib import Path

import pytest

from clutch_rig import bag, errors
from clutch_rig.bag import reader, schema, writer


@pytest.mark.parametrize(("name", "builtin"), [
    ("SchemaError", LookupError), ("NotAnMcapFileError", ValueError),
    ("RecorderStartError", RuntimeError), ("RecorderWriteError", RuntimeError)])
def test_bag_errors_subclass_bag_error(name: str, builtin: type[Exception]) -> None:
    cls = getattr(errors, name)
    assert issubclass(cls, errors.BagError) and issubclass(cls, errors.ClutchRigError)
    assert issubclass(cls, builtin)
    assert getattr(bag, name) is cls
    assert name in bag.__all__ and name in errors.__all__


def test_modules_raise_the_hierarchy_classes(tmp_path: Path) -> None:
    assert reader.NotAnMcapFileError is errors.NotAnMcapFileError
    assert schema.SchemaError is errors.SchemaError
    assert writer.RecorderStartError is errors.RecorderStartError
    not_mcap = tmp_path / "x.mcap"
    not_mcap.write_bytes(b"this is not an MCAP file at all")
    with pytest.raises(errors.BagError, match="is not an MCAP file"):
        list(reader.iter_raw(not_mcap))
    with pytest.raises(errors.BagError):
        schema.message_definition("clutch_msgs/msg/NoSuchMessage")
