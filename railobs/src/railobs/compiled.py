"""Numba compilation for the fixed-rate paths, cached on disk where that is possible.

Numba keeps compiled code beside the source (``__pycache__``) or in
``NUMBA_CACHE_DIR`` / the user's cache directory. Where none of them is
writable (a read-only install under a hardened service account) caching is
impossible and ``numba.njit(cache=True)`` raises; then each start compiles in
memory instead (~10 s), which is slower to start but not wrong, and says so.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any, TypeVar

import numba

Function = TypeVar("Function", bound=Callable[..., Any])


def compiled(*signature: Any) -> Callable[[Function], Function]:
    """``numba.njit`` with the given argument types (compiled now), or lazily without any."""

    def decorate(function: Function) -> Function:
        arguments = (signature,) if signature else ()
        try:
            return numba.njit(*arguments, cache=True)(function)
        except RuntimeError as error:  # "cannot cache function ...: no locator available"
            warnings.warn(
                f"{function.__qualname__}: compiled without a disk cache ({error}); "
                "set NUMBA_CACHE_DIR to a writable directory to keep it between starts",
                RuntimeWarning,
                stacklevel=2,
            )
            return numba.njit(*arguments)(function)

    return decorate
