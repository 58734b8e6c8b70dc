"""Borrowed array views: the hot loops without numba's reference counting.

Every array that a numba function receives, slices or hands to an inlined
helper costs an atomic increment and decrement of its owner's reference
count. In the inner RK4 loop that is dozens of atomic operations per step,
which made the kernel several times slower than plain C (and in a parallel
batch the threads would contend for the same counters). :func:`borrow`
returns a view with no owner (its ``meminfo`` is NULL), so those operations
become no-ops; views sliced from a borrowed array are borrowed too.

This is the one place in scanvib that builds array structures by hand with
numba's internals (``cgutils``). The environment switch
``SCANVIB_NO_BORROW=1`` turns :func:`borrow` into the plain identity (the
arrays are then reference counted as usual, and the kernels several times
slower); the results are the same bits either way
(``tests/sim/test_borrowing.py`` runs the golden cases both ways). The
switch is part of the key of scanvib's kernel cache
(:mod:`scanvib.kernel_cache`), so switching it recompiles.

Rules: borrow only the *arguments* of a kernel, whose owners the caller
holds for the whole call; never return or store a borrowed view.
"""

from __future__ import annotations

import os
from typing import Any

from numba import njit
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["ENABLED", "SWITCH", "borrow"]

#: The environment variable that turns borrowing off (value ``1``).
SWITCH = "SCANVIB_NO_BORROW"
#: Whether :func:`borrow` drops the reference counting (read once, at import).
ENABLED = os.environ.get(SWITCH, "").strip() not in ("1", "true", "yes")


@intrinsic
def _borrowed_view(typingctx: Any, arr: Any) -> Any:
    """A view of ``arr`` with a NULL owner (see the module docstring)."""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        src = context.make_array(arr)(context, builder, value=args[0])
        dst = context.make_array(arr)(context, builder)
        dst.meminfo = cgutils.get_null_value(dst.meminfo.type)
        dst.parent = cgutils.get_null_value(dst.parent.type)
        dst.nitems = src.nitems
        dst.itemsize = src.itemsize
        dst.data = src.data
        dst.shape = src.shape
        dst.strides = src.strides
        return dst._getvalue()

    return arr(arr), codegen


if ENABLED:

    @njit(cache=True, inline="always")
    def borrow(arr):  # type: ignore[no-untyped-def]
        """A view of ``arr`` that numba does not reference-count (compiled code only).

        Examples
        --------
        >>> import numpy as np
        >>> from numba import njit
        >>> @njit
        ... def total(x_):
        ...     x = borrow(x_)
        ...     return x[1:].sum()
        >>> float(total(np.arange(4.0)))
        6.0
        """
        return _borrowed_view(arr)

else:

    @njit(cache=True, inline="always")
    def borrow(arr):  # type: ignore[no-untyped-def]
        """The identity: ``SCANVIB_NO_BORROW`` is set (compiled code only).

        Examples
        --------
        >>> import numpy as np
        >>> from numba import njit
        >>> @njit
        ... def total(x_):
        ...     x = borrow(x_)
        ...     return x[1:].sum()
        >>> float(total(np.arange(4.0)))
        6.0
        """
        return arr
