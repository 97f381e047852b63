"""Ask glibc to keep freed memory for reuse: ingest and training allocate and free big blocks.

Ingest allocates and frees a few large buffers per frame (chunk reads, 60 kB image payloads, the
writer's chunk); a training step allocates and frees tens of MB. glibc returns such memory to the
kernel and faults it back in, and a fresh 4 KiB page costs about 1.9 us in this VM
(docs/performance.md): 40-60 page faults a stereo frame of ingest. Turning off trimming and mmap for
big blocks (the runtime form of
``GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=...``) removed nearly all of
them: about 40 % of ingest's CPU time per frame, 1.15-2.3x faster training. The process keeps its
peak memory, which streaming keeps small (ingest: about 100 MB).
"""

from __future__ import annotations

import ctypes
import sys
from typing import Final

_M_TRIM_THRESHOLD: Final = -1  # mallopt parameters from glibc's malloc.h
_M_MMAP_MAX: Final = -4


def keep_freed_memory() -> bool:
    """Tell glibc to keep freed memory (no trimming, no mmap); False where there is no glibc."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL("libc.so.6")
        ok = libc.mallopt(_M_MMAP_MAX, 0) == 1
        return bool(ok and libc.mallopt(_M_TRIM_THRESHOLD, 2**31 - 1) == 1)
    except (OSError, AttributeError):
        return False
