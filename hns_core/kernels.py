"""Compiled kernels (numba), and the switch between them and the pure numpy code they shadow.

For arrays of a thousand values a numpy call costs a few microseconds whatever it computes, so a
request's analysis was mostly the cost of its ~3,300 calls, not of its arithmetic (issue 22).
The loops that made most of those calls (the λ searches' criteria over their grids, the passes
around RNEA) have a compiled twin here: the same formulas, the same order of operations where
it matters, their matrix products still in BLAS. Sums over a loop may round differently from
numpy's pairwise or BLAS sums, so a compiled result agrees with the numpy one to about 1e-15
relative, not always bit for bit (tests/core/test_kernels.py holds both paths to the same λ and
the same F within 1e-12).

The numpy code stays, and is what runs when numba is not installed or ``HNS_NUMBA=0`` is set
(:data:`ENABLED`). Kernels are compiled on first use and cached on disk (numba's ``cache=True``;
``NUMBA_CACHE_DIR`` says where, and must be writable: the image points it at ``/tmp``), and
:func:`hns_core.analysis.warm_up` compiles them all (by running analyses: this module, which the
numerics import, imports none of them), which the service does before it reports ready.

numba's cache keys a kernel by the content of its own source file only, so a kernel calls compiled
functions of its own module only: one calling another module's would keep that callee's old machine
code in the cache after the callee's module changed alone (tests/core/test_kernels.py holds every kernel
to this).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

__all__ = ["ENABLED", "jit"]


def _wanted() -> bool:
    return os.environ.get("HNS_NUMBA", "1").strip().lower() not in ("0", "false", "no", "off")


try:  # pragma: no branch
    if not _wanted():
        raise ImportError("HNS_NUMBA=0")
    import numba as _numba
except ImportError:  # numba missing or switched off: the numpy code runs
    _numba = None

#: Whether the compiled kernels are used (numba importable and ``HNS_NUMBA`` not 0).
ENABLED: bool = _numba is not None

_KERNELS: list[Any] = []


def jit(fn: Callable[..., Any]) -> Any:
    """``fn`` compiled by numba (no Python objects, cached on disk, the GIL released, numpy's rules
    for a division by zero), or None when :data:`ENABLED` is false: a caller then runs its numpy
    code instead, never ``fn`` interpreted (loops over frames in Python would be slower still)."""
    if _numba is None:
        return None
    compiled = _numba.njit(cache=True, nogil=True, error_model="numpy")(fn)
    _KERNELS.append(compiled)
    return compiled

