"""The process's memory: what a long log's stages free goes back to the system."""

from __future__ import annotations

import contextlib
import sys

# Freed blocks at least this large go back to the system at once (glibc's malloc). Below it
# they are reused from the heap: blocks of 16384 rows (the composition's) stay there, as page
# faults on fresh mappings for each would double that stage's time.
MMAP_THRESHOLD = 2 << 20


def release_freed_memory() -> None:
    """Fix glibc's mmap threshold at :data:`MMAP_THRESHOLD`. By default malloc raises it to
    the largest block freed (up to 32 MiB), so the per-stage arrays of a long log, once
    freed, stay resident and the next stage's pile on top (an hour at 400 Hz: about 300 MB
    more peak). A no-op off Linux or without mallopt."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None).mallopt(-3, MMAP_THRESHOLD)  # M_MMAP_THRESHOLD (fixed from then on)


def return_free_pages() -> None:
    """Give the heap's free pages back to the system (glibc's ``malloc_trim``): blocks under
    :data:`MMAP_THRESHOLD` freed below live ones stay resident otherwise, and a stage that
    follows (the writing) piles on top of them. A no-op off Linux or without malloc_trim."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None).malloc_trim(0)
