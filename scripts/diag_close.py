"""Does the close ever throw the fingers apart? Re-run a check tool's attempts (same backend, seeds, episode config)
and print, per attempt, the outcome and the largest widening of the gripper between two control steps of the close
(a constant-speed close only narrows it; a widening of millimetres is a contact that kicked the fingers apart).

    PYTHONPATH=$PWD .venv/bin/python scripts/diag_close.py ../shared/ycb 037_scissors --attempts 48 \\
        [--only 9,20,27] [--fresh] [--override +attempt.env.grip_contact_offset=0.02]

`--only` runs just those attempt indices; `--fresh` gives each attempt its own env (an attempt's physics also
depends on the attempts before it in an env); root "proxy" for the stand-ins.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from maniskill_tactile.grasp.episode import EpisodeConfig
from maniskill_tactile.seeds import derive_seed


def record_widths(env) -> list[float]:
    """The list that, from now on, gets the gripper width (m, sub-scene 0) each time the env's pad forces are read:
    once per control step of the close and the hold. Clear it between attempts."""
    base = env.unwrapped
    widths: list[float] = []
    read = base.pad_forces

    def recording():
        widths.append(float(base.gripper_width()[0]))
        return read()

    base.pad_forces = recording
    return widths


def largest_widening(widths: list[float], control_freq: float, config: EpisodeConfig | None = None) -> float:
    """m: the largest opening between two recorded control steps within the first ``close_timeout`` of steps (the
    close, and the start of the hold where the close ended sooner); 0 with fewer than two widths."""
    n = int(np.ceil((config or EpisodeConfig()).close_timeout * control_freq))
    return float(np.diff(widths[:n]).max()) if len(widths[:n]) > 1 else 0.0


def main(argv=None):
    from diag_thin_contacts import check_attempts_parser, check_backend  # scripts/ is sys.path[0] as a script

    p = check_attempts_parser("comma list of attempt indices (default: all)")
    p.add_argument("--fresh", action="store_true", help="a fresh env per attempt")
    a = p.parse_args(argv)
    backend, _, seed, scale = check_backend(a)
    only = [int(x) for x in a.only.split(",") if x] or list(range(a.attempts))
    counts: Counter = Counter()
    env = None
    for i in only:
        if env is None or a.fresh:
            env = backend.env(a.object_id, scale, fresh=True)
            widths = record_widths(env)
        widths.clear()
        s = derive_seed(seed, "collect", a.object_id, scale, i)
        r = backend.episode_fn(env, [s], backend.planner, backend.perturbation)
        opened = largest_widening(widths, env.unwrapped.control_freq)
        reason = r.reject_reason[0] or "kept"
        counts[reason] += 1
        counts["widened > 2 mm"] += opened > 0.002
        print(f"attempt {i:3d} seed {s:10d} {reason:18s} largest widening {opened * 1000:6.1f} mm", flush=True)
    print("summary:", dict(counts))


if __name__ == "__main__":
    main()
