"""The process's memory (:mod:`sinsnav.memory`): what a stage frees goes back to the system."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

from sinsnav.memory import MMAP_THRESHOLD, release_freed_memory, return_free_pages


def _rss_mib() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc: Linux only")
def test_freed_heap_blocks_below_a_live_one_go_back():
    """Blocks under the mmap threshold come from the heap; freed below a live block they stay
    resident (the heap's top cannot shrink) until return_free_pages gives their pages back."""
    release_freed_memory()
    n = MMAP_THRESHOLD // 2 // 8
    blocks = [np.ones(n) for _ in range(64)]  # 64 MiB, touched
    keep = np.ones(n)  # live, above them
    del blocks
    before = _rss_mib()
    return_free_pages()
    after = _rss_mib()
    assert before - after > 32, (before, after)
    assert keep.sum() == n
