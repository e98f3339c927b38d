"""railobs.compiled: Numba with its disk cache, and without one where it cannot cache."""

import pytest
from numba import types

from railobs.compiled import compiled


def test_a_function_that_cannot_be_cached_is_compiled_anyway_and_says_so() -> None:
    namespace: dict[str, object] = {}
    exec("def twice(x):\n    return 2.0 * x\n", namespace)  # no source file: no cache locator
    with pytest.warns(RuntimeWarning, match="without a disk cache"):
        twice = compiled(types.float64)(namespace["twice"])  # type: ignore[type-var]
    assert twice(1.5) == 3.0
    assert twice.signatures  # compiled at decoration, not at the first call
