"""Every grasp-selection candidate as a training dataset (v1 layout, docs/dataset_format.md).

The collection keeps one attempt per episode and drops the ones the validity rule rejects. Grasp selection
executes K candidates from one saved state and lifts each, so its candidates are the data a ranking needs: several
grasps of the same object in the same pose, with their outcomes, rejected ones included. `CandidateRecorder` is
the `on_result` hook of `evaluate_selection`; it writes one shard per batch and, on `close()`, ``index.csv`` with
the v1 columns plus ``candidate`` (0 = the planner's first choice) and ``reason`` (the reject reason, "" = valid).
Every candidate of an episode shares the episode's ``seed``. ``label`` is the lift label whatever the run scored on
(``label=stable``); the shards also hold the pose-stable columns (`episode.stable_columns`), as a collection's do.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from maniskill_tactile import keys

from .index import write_index
from .layout import index_path, shards_dir
from .shards import write_shard

COLUMNS = (*keys.INDEX_COLUMNS, "candidate", "reason")


class CandidateRecorder:
    """Writes recorded `SelectionResult`s under ``root`` (``shards/cand-NNNNN.h5`` + ``index.csv`` on close)."""

    def __init__(self, root: str | Path, compression: str = "lzf"):
        self.root = Path(root)
        self.shards = shards_dir(self.root)
        self.compression = compression
        self.rows: list[dict] = []
        self.n_shards = 0
        if index_path(self.root).exists() or (self.shards.is_dir() and any(self.shards.iterdir())):
            raise FileExistsError(f"{self.root} already holds a dataset; record= needs a new or empty folder")
        self.shards.mkdir(parents=True, exist_ok=True)

    def __call__(self, split: str, object_id: str, result, n: int) -> None:
        if result.samples is None:
            raise ValueError("CandidateRecorder needs results from select_grasps(..., record=True)")
        k = len(result.samples)
        # candidate-major [K x B] -> rows ordered by episode then candidate
        sample = {
            name: np.concatenate([np.asarray(s[name])[:n] for s in result.samples])[_episode_major(k, n)]
            for name in result.samples[0]
        }
        name = f"cand-{self.n_shards:05d}.h5"
        attempts = np.arange(k * n)
        attrs = {
            "object_id": object_id, "scale": float(np.asarray(sample[keys.SCALE])[0]), "chunk": self.n_shards,
            "first_attempt": 0, "attempts": k * n, "source": "grasp_selection candidates",
        }  # fmt: skip
        write_shard(self.shards / name, sample, attempts, attempts, attrs, self.compression)
        self.n_shards += 1
        for row in range(k * n):
            ep, j = divmod(row, k)
            self.rows.append({
                "sample_id": len(self.rows), "object_id": object_id, "scale": f"{attrs['scale']:.4f}",
                "label": int(sample[keys.LABEL][row]), "shard": f"shards/{name}", "row": row,
                "seed": int(result.seeds[ep]), "split": split, "candidate": j, "reason": result.reject_reason[ep][j],
            })  # fmt: skip

    def close(self) -> Path:
        """Write ``index.csv`` (atomically); returns its path."""
        return write_index(self.root, self.rows, COLUMNS)


def _episode_major(k: int, n: int) -> np.ndarray:
    """Positions in a candidate-major [K*n] concatenation, reordered to episode-major (episode, candidate)."""
    return (np.arange(k)[None, :] * n + np.arange(n)[:, None]).reshape(-1)
