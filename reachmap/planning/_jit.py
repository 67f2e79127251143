"""One ``prange`` kernel, compiled twice: a parallel and a serial dispatcher.

The planners run the same batch loop on batches of very different sizes: a few elements
(one start pose, one re-plan) or tens of thousands (every k1 candidate). Launching worker
threads costs more than a small batch's work, so each batch kernel exists as

* ``parallel``: ``numba.njit(cache=True, parallel=True)`` (``prange`` runs on threads);
* ``serial``: ``numba.njit(cache=True)`` of the *same* Python function (outside a parallel
  compilation ``prange`` is plain ``range``: ``numba.prange`` is documented as "In
  non-parallel contexts, prange is identical to range").

and the caller picks one by batch size. The loop body is written once; there are no twins
to keep in step. The iterations write disjoint outputs and nothing is reduced, so both
dispatchers give the same results bit for bit (``tests/test_planning_planners.py`` and
``tests/test_planning_expectation.py`` check it on random inputs).

numba's on-disk cache names its index file after the function's module and qualified
name and does not key the entries by the ``parallel`` option (numba issue #6845): two
dispatchers of one Python function would share, and overwrite, one cache entry, and the
parallel kernel could load the serial machine code or the reverse. The serial dispatcher
is therefore built from a copy of the function whose ``__qualname__`` ends in
``__serial``, so that each dispatcher has its own cache files.
"""

from __future__ import annotations

import types
from collections.abc import Callable
from typing import Any

from numba import njit

SERIAL_SUFFIX = "__serial"


class Twin:
    """A batch kernel compiled as a parallel and a serial dispatcher.

    Attributes:
        parallel: ``njit(cache=True, parallel=True)`` dispatcher of the function.
        serial: ``njit(cache=True)`` dispatcher of a renamed copy of the function.
        min_parallel: Batch size from which :meth:`pick` returns the parallel one [-].
    """

    def __init__(self, py_func: Callable[..., Any], min_parallel: int) -> None:
        self.py_func = py_func
        self.min_parallel = int(min_parallel)
        self.parallel = njit(cache=True, parallel=True)(py_func)
        copy = types.FunctionType(py_func.__code__, py_func.__globals__, py_func.__name__,
                                  py_func.__defaults__, py_func.__closure__)
        copy.__qualname__ = py_func.__qualname__ + SERIAL_SUFFIX
        copy.__module__ = py_func.__module__
        copy.__doc__ = py_func.__doc__
        copy.__kwdefaults__ = py_func.__kwdefaults__
        copy.__annotations__ = dict(py_func.__annotations__)
        self.serial = njit(cache=True)(copy)
        self.__doc__ = py_func.__doc__
        self.__name__ = py_func.__name__
        self.__qualname__ = py_func.__qualname__
        self.__module__ = py_func.__module__

    def pick(self, size: int) -> Any:
        """The dispatcher for a batch of ``size`` elements (parallel from ``min_parallel``)."""
        return self.parallel if size >= self.min_parallel else self.serial


def twin(min_parallel: int) -> Callable[[Callable[..., Any]], Twin]:
    """Decorator: ``@twin(256)`` compiles a ``prange`` kernel as a :class:`Twin`."""

    def deco(py_func: Callable[..., Any]) -> Twin:
        return Twin(py_func, min_parallel)

    return deco
