"""Repair the CMake export files of the ROS 2 Jazzy PyPI wheels in a virtual environment.

The wheels were built under /opt/python/cp311-cp311 and their ``*.cmake`` exports still
name that interpreter's include directory and numpy's. This rewrites both paths to the
ones of the venv running this script, so that ``colcon build`` of an interface package
configures. Idempotent: a second run changes nothing.
"""

from __future__ import annotations

import pathlib
import sys
import sysconfig

import numpy

BUILD_PY_INCLUDE = "/opt/python/cp311-cp311/include/python3.11"
BUILD_NP_INCLUDE = "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"


def main() -> int:
    prefix = pathlib.Path(sys.prefix)
    py_include = sysconfig.get_paths()["include"]
    np_include = numpy.get_include()
    changed = 0
    for path in (prefix / "share").rglob("*.cmake"):
        text = path.read_text(errors="surrogateescape")
        if "/opt/python/cp311-cp311" not in text:
            continue
        new = text.replace(BUILD_NP_INCLUDE, np_include).replace(BUILD_PY_INCLUDE, py_include)
        if new != text:
            path.write_text(new, errors="surrogateescape")
            changed += 1
    print(f"fix_ros_wheels: {changed} cmake files repointed to {py_include} and {np_include}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
