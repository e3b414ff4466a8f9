"""Does an attempt's data depend on what its env ran before? (A resumed collection must be bit-identical.)

Runs the real ``sim`` backend of ``conf/collect.yaml`` on one stand-in object: attempts ``0..N-1`` as chunks in
one backend (as a worker does), then chunk ``k`` alone in a fresh backend (as a resumed run does), and compares
every array of the two results byte for byte.

    python scripts/probe_determinism.py --object 005_tomato_soup_can --chunk 3 --chunks 2
"""

from __future__ import annotations

import argparse
import logging
import time

import numpy as np
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from maniskill_tactile import CONFIG_DIR
from maniskill_tactile.collect.backends import make_backend
from maniskill_tactile.seeds import derive_seed

log = logging.getLogger("probe_determinism")


def run_chunks(attempt_cfg: dict, obj: str, scale: float, seeds: list[int], chunk: int) -> tuple[list, float]:
    backend = make_backend(attempt_cfg)
    t = time.perf_counter()
    try:
        out = [backend.run(obj, scale, seeds[a : a + chunk]) for a in range(0, len(seeds), chunk)]
    finally:
        backend.close()
    return out, time.perf_counter() - t


def compare(a, b) -> list[str]:
    diffs = []
    for k in sorted(a.sample):
        x, y = np.asarray(a.sample[k]), np.asarray(b.sample[k])
        if x.dtype.kind in "OUS":
            same = list(map(str, x.ravel())) == list(map(str, y.ravel()))
            err = 0.0
        else:
            same = x.tobytes() == y.tobytes()
            err = float(np.max(np.abs(x.astype(np.float64) - y.astype(np.float64)))) if x.size else 0.0
        if not same:
            diffs.append(f"{k}: max |diff| {err:.3g}")
    if list(a.reject_reason) != list(b.reject_reason):
        diffs.append(f"reject_reason {list(a.reject_reason)} != {list(b.reject_reason)}")
    return diffs


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--object", default="005_tomato_soup_can", help="catalog object id (its proxy stand-in is used)")
    p.add_argument("--scale", type=float, default=0.8, help="object scale")
    p.add_argument("--chunk", type=int, default=3, help="attempts per chunk")
    p.add_argument("--chunks", type=int, default=2, help="chunks run in one env before the compared one")
    p.add_argument("--side", type=int, default=64, help="side camera size")
    p.add_argument("overrides", nargs="*", help="extra collect.yaml overrides, e.g. attempt.num_envs=2")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base=None):
        cfg = compose("collect", overrides=["out=/tmp/unused", "objects.source=proxy",
                                            f"attempt.env.side_camera_size={args.side}", *args.overrides])
    attempt_cfg = OmegaConf.to_container(cfg.attempt, resolve=True)
    n = args.chunk * (args.chunks + 1)
    seeds = [derive_seed(0, "collect", args.object, args.scale, i) for i in range(n)]
    straight, t1 = run_chunks(attempt_cfg, args.object, args.scale, seeds, args.chunk)
    last = seeds[n - args.chunk :]
    resumed, t2 = run_chunks(attempt_cfg, args.object, args.scale, last, args.chunk)
    diffs = compare(straight[-1], resumed[0])
    log.info("straight: %d chunks in %.1f s; resumed chunk alone: %.1f s", len(straight), t1, t2)
    log.info("chunk %d after %d chunks in the same env vs alone in a fresh env: %s", args.chunks, args.chunks,
             "byte-identical" if not diffs else "DIFFERENT\n  " + "\n  ".join(diffs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
