"""Point the ROS message wheels' exported CMake files at this venv's Python and numpy headers.

The wheels were built in a manylinux image, so files such as
``<venv>/share/std_msgs/cmake/export_std_msgs__rosidl_generator_pyExport.cmake`` name
``/opt/python/cp311-cp311/include/python3.11`` and the builder's numpy include directory. CMake's
generate step fails on those missing paths. Only files inside the given venv are rewritten.
"""

from __future__ import annotations

import sys
import sysconfig
from pathlib import Path

import numpy

BUILDER_PY_INCLUDE = "/opt/python/cp311-cp311/include/python3.11"
BUILDER_NUMPY_INCLUDE = "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"


def main(venv: str) -> int:
    py_include = sysconfig.get_paths()["include"]
    np_include = numpy.get_include()
    changed = 0
    for path in Path(venv, "share").glob("*/cmake/*.cmake"):
        text = path.read_text()
        if "/opt/python/cp311-cp311" not in text:
            continue
        new = text.replace(BUILDER_NUMPY_INCLUDE, np_include).replace(
            BUILDER_PY_INCLUDE, py_include
        )
        if new != text:
            path.write_text(new)
            changed += 1
    print(
        f"[setup] pointed {changed} CMake export files at {py_include} and {np_include}",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
