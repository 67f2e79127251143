"""Map files: the HDF5 contract of ``docs/map-format.md`` (atomic writes, integrity digests,
schema checks). Nothing here unpickles or evaluates what it reads.

``load_map(path, height=h)`` reads one layer (a :class:`~reachmap.maps.ReachMap`, the
planners' input); ``load_stack(path)`` every layer (a :class:`~reachmap.maps.MapStack`);
``save_map`` writes either.
"""

from reachmap.io.hdf5 import (
    FRAME,
    UNITS,
    MapWriteError,
    array_sha256,
    attrs_sha256,
    layer_attrs_sha256,
    load_map,
    load_stack,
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
    "layer_attrs_sha256",
    "load_map",
    "load_stack",
    "read_header",
    "robot_sha256",
    "save_map",
]
