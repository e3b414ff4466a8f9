"""Does a killed and resumed collection lose, duplicate or change anything? Kill it at random points and check.

A reference dataset is collected straight through with ``workers=1``; then the same command with ``workers=2`` is
started on another folder and SIGKILLed ``--kills`` times at seeded random moments -- alternately the parent and
one of its worker processes -- and re-run after each kill, then run to the end. Checks: no process of a killed
run is left (its workers die with it), every shard, sidecar, selection CSV and ``index.csv`` byte-identical to
the reference, no sample lost or duplicated.

    python scripts/kill_test.py --kills 12 --out /tmp/kill_test        # fake backend (the default)
"""

from __future__ import annotations

import argparse
import logging
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import psutil

log = logging.getLogger("kill_test")
REPO = Path(__file__).resolve().parents[1]
OBJECTS = "[obj_a,obj_b,obj_c,obj_d]"
ARGS = [
    f"objects.ids={OBJECTS}", "attempt.backend=fake", "selection.attempts_per_scale=8", "selection.chunk_size=4",
    "selection.tactile_attempts=12", "collection.valid_per_object=12", "collection.max_attempts_per_object=40",
    "collection.chunk_size=4", "num_samples=null", "progress=false",
]  # fmt: skip


def command(out: Path, workers: int, delay_s: float) -> list[str]:
    return [sys.executable, "-m", "maniskill_tactile.collect", f"out={out}", f"workers={workers}",
            f"attempt.fake.delay_s={delay_s}", *ARGS]  # fmt: skip


def files(root: Path) -> dict[str, bytes]:
    """Every data file of a dataset (not the card, logs, locks or job metadata, which record when and how)."""
    want = [p for p in root.glob("shards/*") if not p.name.endswith(".timings.json")]  # wall-clock seconds
    want += [*root.glob("selection/**/*.*"), root / "index.csv", root / "rejected.csv"]
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(want) if p.is_file()}


def wait_gone(pids: list[int], timeout: float) -> list[int]:
    """The pids still running after ``timeout`` seconds."""
    deadline = time.time() + timeout
    alive = list(pids)
    while alive and time.time() < deadline:
        alive = [p for p in alive if psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE]
        time.sleep(0.1)
    return alive


def worker_pids(me: psutil.Process) -> list[int]:
    """The pool's worker processes of a collection (not multiprocessing's resource tracker)."""
    return [c.pid for c in me.children() if "spawn_main" in " ".join(c.cmdline())]


def kill_once(out: Path, rng: random.Random, target: str, workers: int, delay_s: float) -> dict:
    """Start the command, SIGKILL ``target`` ("parent" or "worker") at a random moment, wait for the rest."""
    # the moment: after a random number (1..6) of new data files and a random fraction of an attempt, so kills
    # land before, between and inside work units; a worker kill also waits for the pool to exist
    t0 = time.time()
    before = len(files(out)) if out.exists() else 0
    proc = subprocess.Popen(command(out, workers, delay_s), cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    me = psutil.Process(proc.pid)
    goal = before + rng.randint(0 if target == "parent" else 1, 6)
    while proc.poll() is None and (len(files(out)) if out.exists() else 0) < goal:
        time.sleep(0.01)
    time.sleep(rng.uniform(0.0, 4 * delay_s))
    at = time.time() - t0
    if proc.poll() is not None:
        return dict(target=target, at=round(at, 2), killed="none (it had finished)", left=[], rc=proc.returncode)
    children = [c.pid for c in me.children(recursive=True)]
    workers_now = worker_pids(me)
    if target == "worker" and workers_now:
        victim = rng.choice(workers_now)
    else:
        victim, target = proc.pid, "parent"
    os.kill(victim, signal.SIGKILL)
    try:
        proc.wait(60)  # a killed worker makes the parent fail (BrokenProcessPool) and end the others
    except subprocess.TimeoutExpired:
        proc.kill()
    left = wait_gone([proc.pid, *children], 15.0)
    return dict(target=target, at=round(at, 2), killed=victim, left=left, rc=proc.returncode,
                shards=len(list((out / "shards").glob("*.h5"))))  # fmt: skip


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--kills", type=int, default=12, help="how many times to SIGKILL the run (default 12)")
    p.add_argument("--out", type=Path, default=Path("/tmp/kill_test"),
                   help="working folder, emptied first: reference/ and killed/ datasets (default /tmp/kill_test)")
    p.add_argument("--seed", type=int, default=0, help="seed of the kill moments and targets")
    p.add_argument("--delay", type=float, default=0.05, help="seconds per fake attempt")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    rng = random.Random(args.seed)
    shutil.rmtree(args.out, ignore_errors=True)
    ref, out = args.out / "reference", args.out / "killed"
    t = time.time()
    done = subprocess.run(command(ref, 1, 0.0), cwd=REPO, capture_output=True, text=True)
    if done.returncode:
        log.error("reference run failed:\n%s", done.stderr[-3000:])
        return 1
    log.info("reference (workers=1, straight through): %d files, %.1f s", len(files(ref)), time.time() - t)
    leftovers = 0
    for i in range(args.kills):
        r = kill_once(out, rng, "parent" if i % 2 == 0 else "worker", 2, args.delay)
        leftovers += len(r["left"])
        log.info("kill %2d: %-6s pid %s at %.2f s -> rc %s, %s shards on disk, processes left: %s", i + 1,
                 r["target"], r["killed"], r["at"], r["rc"], r.get("shards", "?"), r["left"] or "none")  # fmt: skip
    done = subprocess.run(command(out, 2, 0.0), cwd=REPO, capture_output=True, text=True)
    if done.returncode:
        log.error("final resume failed:\n%s", done.stderr[-3000:])
        return 1
    a, b = files(ref), files(out)
    differ = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    ia, ib = pd.read_csv(ref / "index.csv"), pd.read_csv(out / "index.csv")
    lost = sorted(set(ia["sample_id"]) - set(ib["sample_id"]))
    dup = int(ib.duplicated(["shard", "row"]).sum() + ib["sample_id"].duplicated().sum())
    log.info("after %d kills + resume (workers=2): %d files compared, %d differ %s; samples %d vs %d, lost %d, "
             "duplicated %d; processes left behind %d", args.kills, len(a), len(differ), differ[:5], len(ib),
             len(ia), len(lost), dup, leftovers)  # fmt: skip
    ok = not differ and not lost and not dup and not leftovers and len(a) == len(b)
    log.info("RESULT: %s", "PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
