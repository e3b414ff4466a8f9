"""Dataset collection: object selection, sharded HDF5 storage with resume, balancing, index and dataset card.

Library entry points (the CLI ``python -m maniskill_tactile.collect`` wraps :func:`collect`)::

    from maniskill_tactile.collect import collect, finalize, derive_seed, plan_balance, best_scale
"""

from .balance import balanced_counts, plan_balance, take_rows
from .finalize import finalize, read_index, write_selection
from .pipeline import collect, settings_from_cfg
from .runner import ObjectWorker, Settings, run_objects
from .seeds import derive_seed
from .selection import Decision, ScaleStats, best_scale, decide, read_scales
from .storage import CorruptShardError, read_shard_info, write_shard

__all__ = [
    "CorruptShardError", "Decision", "ObjectWorker", "ScaleStats", "Settings", "balanced_counts", "best_scale",
    "collect", "decide", "derive_seed", "finalize", "plan_balance", "read_index", "read_scales",
    "read_shard_info", "run_objects", "settings_from_cfg", "take_rows", "write_selection", "write_shard",
]  # fmt: skip
