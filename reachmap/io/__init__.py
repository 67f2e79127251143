"""Map files: the HDF5 contract of ``docs/map-format.md`` (atomic writes, integrity digests,
schema checks). Nothing here unpickles or evaluates what it reads."""

from reachmap.io.hdf5 import (
    FRAME,
    UNITS,
    MapWriteError,
    array_sha256,
    attrs_sha256,
    load_map,
    read_header,
    robot_sha256,
    save_map,
)

__all__ = [
    "FRAME",
    "UNITS",
    "MapWriteError",
    "array_sha256",
    "attrs_sha256",
    "load_map",
    "read_header",
    "robot_sha256",
    "save_map",
]
