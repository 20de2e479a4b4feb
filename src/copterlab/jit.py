"""The decorator of copterlab's allocation-free hot-path kernels (below layer 0: every
module that compiles kernels imports it).

``@kernel`` is ``numba.njit(cache=True, _nrt=False, error_model="numpy")``:

* ``_nrt=False`` (a private numba option) compiles without numba's reference
  counting. The kernels allocate nothing and return no array, so the arrays
  they are passed need no counting, and a call that passes arrays costs no
  atomic increments (docs/performance.md: −1.2 µs a closed-loop step). Such a
  function passes the setting on to undecorated functions it calls: a kernel
  calls only other kernels (and Python's arithmetic and ``math``).
* ``error_model="numpy"`` with no ``raise`` statement: nothing in a kernel
  raises. Exceptions leaving a function compiled without NRT are not reliable —
  after an unrelated change of the packed layout, ``rk4_step`` called from
  compiled code reported a ``ZeroDivisionError`` (or a garbled exception) that
  no division caused, at -O3 only. A zero divisor now gives inf/NaN, which the
  closed loop reports as a non-finite state. ``tests/unit/test_kernels.py``
  checks from the source that no kernel raises and that kernels call only
  kernels (a plain ``@njit`` helper would bring its zero-division checks).
"""

from __future__ import annotations

from collections.abc import Callable

from numba import njit


def kernel(fn: Callable | None = None, *, inline: bool = False) -> Callable:
    """Compile ``fn`` as a hot-path kernel (see the module docstring).

    ``@kernel(inline=True)`` inlines it into its callers at numba's IR level
    (``inline="always"``): for small kernels on the derivative's critical path,
    where a call's argument marshalling (seven words an array) and register
    spills cost more than the work."""
    opts = dict(cache=True, _nrt=False, error_model="numpy")
    if inline:
        opts["inline"] = "always"
    if fn is None:
        return njit(**opts)
    return njit(**opts)(fn)
