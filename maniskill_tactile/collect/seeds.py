"""Deterministic per-attempt seeds and the chunk layout of a collection.

Every attempt's seed is a pure function of (base seed, stage, object, scale, attempt index), so any worker, any
shard job and any resumed run reproduces exactly the same attempt without coordinating with the others.
"""

from __future__ import annotations

import hashlib

# Seeds are drawn below 2**31 because ManiSkill seeds ``np.random.RandomState`` with them (which needs < 2**32)
# and some callers pass them through int32 tensors.
SEED_BITS = 31


def derive_seed(base_seed: int, stage: str, object_id: str, scale: float, attempt: int) -> int:
    """The seed of attempt ``attempt`` of ``object_id`` at ``scale`` in ``stage`` ("selection" | "collect").

    A hash rather than ``base + attempt``: neighbouring objects/scales/stages must not share seeds, and the
    result must not depend on how attempts were split into chunks, workers or shard jobs.
    """
    key = f"{int(base_seed)}|{stage}|{object_id}|{float(scale):.4f}|{int(attempt)}".encode()
    return int.from_bytes(hashlib.sha256(key).digest()[:8], "little") & ((1 << SEED_BITS) - 1)


def chunk_ranges(start: int, stop: int, chunk_size: int) -> list[tuple[int, int]]:
    """Half-open attempt ranges [a, b) of at most ``chunk_size`` attempts covering [start, stop)."""
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    return [(a, min(a + chunk_size, stop)) for a in range(start, stop, chunk_size)]


def scale_tag(scale: float) -> str:
    """File-name tag of a scale: 0.7 -> "s0.70"."""
    return f"s{float(scale):.2f}"
