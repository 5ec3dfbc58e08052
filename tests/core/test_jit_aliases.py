"""The compiled loop's pipeline drops array aliases (``b = a``), each a reference count where it runs.

Numba's inliner (``inline="always"``) binds every parameter of an inlined
function to the caller's argument in this form; in the simulator's loop these
were an atomic increment and decrement per array per internal step.
"""

import collections
import io
import re

import numpy as np
import pytest

pytest.importorskip("numba")
from numba import njit  # noqa: E402

from forcekit._core.jit import alias_free_pipeline  # noqa: E402


def _aliased(a, x):
    b = a                  # bound once to an argument: renamed to it
    c = x
    if a[0] > 0.0:
        c = a              # bound twice: kept
    s = 0.0
    for i in range(b.shape[0]):
        s += b[i] * c[i]
    return s


def _array_aliases(dispatcher):
    """The ``target = source`` array assignments of the typed IR, with each target's binding count."""
    buf = io.StringIO()
    dispatcher.inspect_types(file=buf)
    pairs = re.findall(r"#\s+([\w.$]+) = ([\w.$]+)  :: array", buf.getvalue())
    return pairs, collections.Counter(t for t, _ in pairs)


@pytest.mark.parametrize("first", [1.0, -1.0])
def test_array_aliases_bound_once_are_renamed_and_results_are_unchanged(first):
    a, x = np.array([first, 2.0, 3.0]), np.array([4.0, 5.0, 6.0])
    plain = njit(_aliased)
    lean = njit(pipeline_class=alias_free_pipeline())(_aliased)
    assert lean(a, x) == plain(a, x) == _aliased(a, x)
    before, _ = _array_aliases(plain)
    after, bound = _array_aliases(lean)
    assert ("b", "a") in before and ("b", "a") not in after
    assert after, "the merge of c's two values must stay"
    assert all(bound[t] > 1 for t, _ in after)    # only names bound twice are left
