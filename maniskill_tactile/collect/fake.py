"""A deterministic stand-in for the simulator: same interface as the real env + episode, no SAPIEN.

Everything an attempt returns is a function of its seed (and the object/scale), so tests can check resume and
sharding reproduce a dataset exactly. The success probability peaks at an object-specific scale, so the
selection stage has something to choose.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass

import numpy as np

from maniskill_tactile import keys
from maniskill_tactile.grasp.episode import EpisodeResult

from .attempts import AttemptBackend


def _unit(*parts) -> float:
    """A deterministic number in [0, 1) from the parts (stable across processes, unlike hash())."""
    h = hashlib.sha256("|".join(map(str, parts)).encode()).digest()
    return int.from_bytes(h[:8], "little") / 2**64


@dataclass
class FakeEnv:
    object_id: str
    scale: float
    image_size: int = 16
    tactile_size: tuple[int, int] = (12, 10)
    delay_s: float = 0.0
    reject_share: float = 0.3
    success: dict[str, float] | None = None  # fixed success probability per object (else scale-dependent)
    reject: dict[str, float] | None = None  # fixed reject probability per object

    def p_success(self) -> float:
        if self.success and self.object_id in self.success:
            return float(self.success[self.object_id])
        peak = 0.6 + 0.1 * int(_unit("peak", self.object_id) * 4)
        return float(np.clip(0.85 - 2.0 * abs(self.scale - peak), 0.05, 0.95))

    def p_reject(self) -> float:
        if self.reject and self.object_id in self.reject:
            return float(self.reject[self.object_id])
        return self.reject_share

    def close(self) -> None:
        pass


def fake_episode(env: FakeEnv, seeds: list[int], planner=None, perturbation=None) -> EpisodeResult:
    """Deterministic attempts: one RNG per seed, so the same seed gives the same attempt in any batch."""
    s, (th, tw) = env.image_size, tuple(env.tactile_size)
    rows, labels, reasons = [], [], []
    for seed in seeds:
        if env.delay_s:
            time.sleep(env.delay_s)
        rng = np.random.default_rng([int(seed), int(env.scale * 100), int(_unit(env.object_id) * 2**31)])
        label = rng.random() < env.p_success()
        reason = ""
        if rng.random() < env.p_reject():
            reason = keys.REJECT_REASONS[int(rng.integers(len(keys.REJECT_REASONS)))]
        rows.append(
            {
                keys.SIDE_RGB: rng.integers(0, 256, (s, s, 3), dtype=np.uint8),
                keys.SIDE_DEPTH: rng.uniform(0.3, 1.0, (s, s)).astype(np.float32),
                keys.TACTILE_LEFT_RGB: rng.integers(0, 256, (th, tw, 3), dtype=np.uint8),
                keys.TACTILE_RIGHT_RGB: rng.integers(0, 256, (th, tw, 3), dtype=np.uint8),
                keys.TACTILE_LEFT_DEFORMATION: rng.uniform(0, 1e-3, (th, tw)).astype(np.float32),
                keys.TACTILE_RIGHT_DEFORMATION: rng.uniform(0, 1e-3, (th, tw)).astype(np.float32),
                keys.PAD_FORCE: rng.uniform(0, 10, 2).astype(np.float32),
                keys.GRIPPER_WIDTH: np.float32(rng.uniform(0, 0.08)),
                keys.GRASP: rng.uniform(-0.1, 0.1, 6).astype(np.float32),
                keys.OBJECT_POSE: rng.uniform(-0.1, 0.1, 7).astype(np.float32),
                keys.OBJECT_ID: env.object_id,
                keys.MESH_SOURCE: "proxy",
                keys.SCALE: np.float32(env.scale),
                keys.SEED: np.int64(seed),
                keys.LABEL: np.uint8(label),
                # drawn last, so every value above is what it was before these columns existed
                keys.HOLD_ROTATION_DEG: np.float32(rot := rng.exponential(4.0)),
                keys.HOLD_SLIP_MM: np.float32(slip := rng.exponential(4.0)),
                keys.LABEL_STABLE: np.uint8(label and rot < 10 and slip < 10),
                keys.NEED_FORCE: np.float32(1.0),
            }
        )
        labels.append(label)
        reasons.append(reason)
    sample = {k: np.stack([np.asarray(r[k]) for r in rows]) for k in rows[0]}
    return EpisodeResult(
        sample, np.asarray(labels, dtype=bool), reasons, {"fake": env.delay_s * len(seeds)}
    )


def fake_backend(
    num_envs: int = 1, unfit: dict[str, list[float]] | None = None, fresh_env: str = "chunk", **env_kwargs
) -> AttemptBackend:
    """A backend over :class:`FakeEnv` (keyword arguments are its fields); ``unfit`` lists, per object, scales
    that "do not fit the gripper"."""

    def make_env(object_id: str, scale: float) -> FakeEnv:
        return FakeEnv(object_id, scale, **env_kwargs)

    def feasible(object_id: str, scales: list[float]) -> list[float]:
        bad = {round(float(x), 4) for x in (unfit or {}).get(object_id, [])}
        return [x for x in scales if round(float(x), 4) not in bad]

    return AttemptBackend(make_env, fake_episode, num_envs=num_envs, feasible_scales=feasible, fresh_env=fresh_env)
