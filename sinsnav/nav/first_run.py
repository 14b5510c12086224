"""The kernels a compile helper compiles on a cold numba cache while ``process`` compiles the
others (two cores; see :func:`sinsnav.jit.compile_in_helper`), each for the argument types of
its call in the pipeline.

``measure`` (all the measurement models) is what the forward filter's kernel needs first
and does not compile itself meanwhile: its propagation (``propagate_epochs``) compiles here
while the helper compiles ``measure``. Then, while the forward kernel itself compiles here, the
kernels the pipeline runs after it: the smoother and the free-running attitude. A signature
that no longer matches the call costs only time: that kernel is then compiled here as well
(``tests/test_first_run.py`` checks that each is compiled once).
"""

from __future__ import annotations

from typing import Any

from numba import types

from .measurements import measure
from .smoother import rts_backward_into
from .strapdown import free_attitude_at


def kernels() -> list[tuple[str, Any, tuple[Any, ...]]]:
    """(name, dispatcher, argument types) of each kernel, in the order the pipeline needs them."""
    vec, mat = types.float64[::1], types.float64[:, ::1]
    i8, f8, b1 = types.int64, types.float64, types.boolean
    ivec = types.int64[::1]
    return [
        # measure(kind, event row, params, epoch time, nominal, mat_nb, rate, acceleration)
        ("measure", measure, (i8, vec, vec, f8, vec, mat, vec, vec)),
        ("rts_backward_into", rts_backward_into, (mat, ivec, ivec, mat, mat, mat, mat, mat)),
        ("free_attitude_at", free_attitude_at, (vec, mat, b1, i8, i8, vec, mat, vec, mat, i8)),
    ]
