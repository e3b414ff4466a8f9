"""Attempt metadata rows (no images): object-selection CSVs, the rejected sidecar of each shard, rejected.csv."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from maniskill_tactile import keys

ATTEMPT_COLUMNS = (
    "object_id", "scale", "attempt", "seed", "reason", "label", "pad_force_left", "pad_force_right", "hold_force",
    "grasp_x", "grasp_y", "grasp_z", "grasp_yaw", "grasp_width", "grasp_quality", "gripper_width",
    "hold_rotation_deg", "hold_slip_mm", "label_stable", "need_force",
)  # fmt: skip
# the pose-stable columns and the needed force, copied from the sample where it has them ("" where not)
_SCALAR_COLUMNS = (keys.HOLD_ROTATION_DEG, keys.HOLD_SLIP_MM, keys.LABEL_STABLE, keys.NEED_FORCE)


def attempt_rows(
    result,
    object_id: str,
    scale: float,
    attempts: Sequence[int],
    seeds: Sequence[int],
    which: np.ndarray | None = None,
) -> list[dict]:
    """Metadata rows of the attempts of an episode result (``sample``, ``label``, ``reject_reason``: an
    `EpisodeResult`); ``which`` selects positions."""
    s = result.sample
    idx = range(len(seeds)) if which is None else np.flatnonzero(which)
    force = s.get(keys.PAD_FORCE)
    hold = s.get(keys.HOLD_FORCE)
    grasp = s.get(keys.GRASP)
    width = s.get(keys.GRIPPER_WIDTH)
    rows = []
    for i in idx:
        r = dict.fromkeys(ATTEMPT_COLUMNS, "")
        r.update(object_id=object_id, scale=f"{scale:.4f}", attempt=int(attempts[i]), seed=int(seeds[i]))
        r.update(reason=result.reject_reason[i] or "", label=int(bool(result.label[i])))
        if force is not None:
            r.update(pad_force_left=f"{float(force[i][0]):.5g}", pad_force_right=f"{float(force[i][1]):.5g}")
        if hold is not None:
            r["hold_force"] = f"{float(hold[i]):.5g}"
        if grasp is not None:
            for name, v in zip(("x", "y", "z", "yaw", "width", "quality"), grasp[i], strict=False):
                r[f"grasp_{name}"] = f"{float(v):.6g}"
        if width is not None:
            r["gripper_width"] = f"{float(width[i]):.6g}"
        for name in _SCALAR_COLUMNS:
            if s.get(name) is not None:
                v = s[name][i]
                r[name] = int(v) if name == keys.LABEL_STABLE else f"{float(v):.5g}"
        rows.append(r)
    return rows
