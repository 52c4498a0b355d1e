"""Small helpers for bulk work (no RDF, usable on both sides of the knowledge/runtime seam)."""
from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def paused_gc() -> Iterator[None]:
    """Pause Python's cyclic garbage collector while a block allocates many long-lived objects (a map's SAs,
    a regeneration's behavior areas): each automatic collection would scan every object the process holds,
    which made allocation the largest cost of a 100,000-SA map. Reference counting still frees everything
    at once; the collector runs again (and catches up on cycles) when the block ends. Nests."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


__all__ = ["paused_gc"]
