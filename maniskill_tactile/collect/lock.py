"""One writer per dataset part: a lock file per collection job in ``<out>/meta/locks/``.

Shard jobs of one multi-job run (``shard=k num_shards=n``, n > 1, distinct k) write disjoint files and may run
together; every other pair of runs on one folder conflicts (two copies of one command, a merge while a job
writes, runs with other shard splits). A lock records pid, host, the process's start time, the command and a
heartbeat (wall-clock time, refreshed by a thread of the holder every ``heartbeat_s``). It is stale, and taken
over with a warning, when

- it was written on this host and its process is gone (pid dead, or reused by a process started later): at once;
- it was written on another host (whose pids cannot be checked from here) and its heartbeat is older than
  ``expiry_s`` (``lock_expiry_s``; None: never), or the run was started with ``break_lock=true``.

``break_lock`` never breaks the lock of a process that is running on this host: that run is known to be alive, and
two writers would interleave shards and the index; stop it instead.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import threading
import time
from pathlib import Path

from maniskill_tactile.dataset.layout import lock_dir

log = logging.getLogger(__name__)

# a live holder rewrites its heartbeat this often (or 5x per expiry when that is shorter): a run that died is
# known to be gone ~expiry_s after its last beat, a live one would have to miss 20 beats in a row to look dead
HEARTBEAT_S = 30.0
LOCK_EXPIRY_S = 600.0


class DatasetLockedError(RuntimeError):
    """Another live run is writing the same dataset folder."""


def _start_time(pid: int) -> str | None:
    """The process's start time in clock ticks since boot (Linux /proc), None where unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[19]  # field 22; the command name in (...) may contain spaces


def _alive_here(rec: dict) -> bool:
    """Is the process of a lock written on this host still running?"""
    pid = int(rec.get("pid", -1))
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # exists, owned by someone else
    start = _start_time(pid)
    return start is None or rec.get("start") in (None, start)  # a reused pid has another start time


def _conflicts(a: dict, b: dict) -> bool:
    """Two jobs that may not run together: anything but distinct shards of one multi-job split."""
    return not (a["num_shards"] == b["num_shards"] > 1 and a["shard"] != b["shard"]
                and "merge" not in (a["stage"], b["stage"]))  # fmt: skip


def _age(rec: dict) -> float | None:
    """Seconds since the record's last heartbeat (None: written before locks had one)."""
    beat = rec.get("heartbeat")
    return None if beat is None else max(0.0, time.time() - float(beat))  # clock skew: a beat "ahead" is fresh


class DatasetLock:
    """``with DatasetLock(root, shard, num_shards, stage, command, expiry_s=600, break_lock=False):`` -- raises
    `DatasetLockedError` naming the other run (pid, host, heartbeat, when it expires) when a conflicting live run
    holds a lock on ``root``; takes stale locks over (see the module docstring)."""

    def __init__(self, root: str | Path, shard: int = 0, num_shards: int = 1, stage: str = "all",
                 command: str = "", expiry_s: float | None = LOCK_EXPIRY_S, break_lock: bool = False,
                 heartbeat_s: float | None = None):  # fmt: skip
        self.dir = lock_dir(root)
        self.expiry_s, self.break_lock = expiry_s, bool(break_lock)
        self.heartbeat_s = heartbeat_s or (HEARTBEAT_S if expiry_s is None else min(HEARTBEAT_S, expiry_s / 5))
        self.host = socket.gethostname()
        self.record = dict(pid=os.getpid(), host=self.host, start=_start_time(os.getpid()),
                           shard=int(shard), num_shards=int(num_shards), stage=str(stage), command=command,
                           since=time.strftime("%Y-%m-%d %H:%M:%S"), heartbeat=time.time(),
                           token=os.urandom(8).hex())  # fmt: skip
        name = "merge" if stage == "merge" else f"shard{int(shard)}-of-{int(num_shards)}"
        self.path = self.dir / f"{name}.lock"
        self.held = False
        self._stop = threading.Event()
        self._beater: threading.Thread | None = None

    def _read(self, path: Path) -> dict | None:
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError):
            return None  # vanished meanwhile, or not a lock record

    def _stale(self, rec: dict | None) -> str | None:
        """Why the lock ``rec`` may be taken over, None while its run counts as alive."""
        if rec is None:
            return "unreadable"
        if rec.get("host") == self.host:
            return None if _alive_here(rec) else f"pid {rec.get('pid')} is gone"
        age = _age(rec)
        if age is not None and self.expiry_s is not None and age > self.expiry_s:
            return f"host {rec.get('host')}, heartbeat {age:.0f}s ago, older than lock_expiry_s={self.expiry_s:g}"
        return None

    def _breaks(self, rec: dict) -> bool:
        """break_lock=true: a live-looking lock of another host goes (its pid cannot be checked from here)."""
        if not self.break_lock or rec.get("host") == self.host:
            return False
        age = _age(rec)
        log.warning("break_lock=true: breaking the lock of pid %s on host %s (heartbeat %s ago, stage=%s, shard "
                    "%s of %s): if that run is still alive, two runs now write %s", rec.get("pid"), rec.get("host"),
                    "?" if age is None else f"{age:.0f}s", rec.get("stage"), rec.get("shard"),
                    rec.get("num_shards"), self.dir.parent.parent)  # fmt: skip
        return True

    def acquire(self) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        # written under a private name, then hard-linked into place: link() fails when the name exists (the
        # exclusive create) and the lock is never seen half written
        mine = self.dir / f".{self.path.name}.{os.getpid()}.tmp"
        self.record["heartbeat"] = time.time()
        mine.write_text(json.dumps(self.record))
        for _ in range(3):
            try:
                os.link(mine, self.path)
            except FileExistsError:
                rec = self._read(self.path)
                why = self._stale(rec)
                if why is None and not self._breaks(rec):
                    mine.unlink(missing_ok=True)
                    raise DatasetLockedError(self._message(rec, self.path)) from None
                if why is not None:
                    log.warning("taking over the stale lock %s (%s)", self.path, why)
                self.path.unlink(missing_ok=True)
                continue
            self.held = True
            break
        else:
            mine.unlink(missing_ok=True)
            raise DatasetLockedError(f"could not create the lock file {self.path}; another run keeps replacing it")
        mine.unlink(missing_ok=True)
        # our own file exists now; a run starting after this point sees it, so checking the others is race-free
        for other in sorted(self.dir.glob("*.lock")):
            if other == self.path:
                continue
            rec = self._read(other)
            why = self._stale(rec)
            if why is not None:
                log.warning("removing the stale lock %s (%s)", other, why)
                other.unlink(missing_ok=True)
            elif _conflicts(self.record, rec):
                if not self._breaks(rec):
                    self.release()
                    raise DatasetLockedError(self._message(rec, other))
                other.unlink(missing_ok=True)
        self._stop.clear()
        self._beater = threading.Thread(target=self._beat, name=f"lock-heartbeat-{self.path.name}", daemon=True)
        self._beater.start()

    def _mine(self, rec: dict | None) -> bool:
        return rec is not None and rec.get("token") == self.record["token"]  # this object's, not just this pid's

    def _beat(self) -> None:
        """The holder's heartbeat: rewrite the lock with a fresh time (tmp + rename: never seen half written)."""
        tmp = self.dir / f".{self.path.name}.{os.getpid()}.beat"
        while not self._stop.wait(self.heartbeat_s):
            if not self._mine(self._read(self.path)):
                # another run decided this one was gone (break_lock, or no beat for lock_expiry_s: a frozen
                # process or a hung filesystem) and holds the folder now; beating on would overwrite its lock
                log.error("the lock %s was taken over by another run: this run no longer holds %s; stop one of "
                          "the two", self.path, self.dir.parent.parent)  # fmt: skip
                self.held = False
                return
            self.record["heartbeat"] = time.time()
            try:
                tmp.write_text(json.dumps(self.record))
                os.replace(tmp, self.path)
            except OSError as e:  # a full disk or a hung mount must not kill the run; the next beat retries
                log.warning("could not refresh the heartbeat of %s: %s", self.path, e)

    def _message(self, rec: dict, path: Path) -> str:
        root, pid, host = self.dir.parent.parent, rec.get("pid"), rec.get("host")
        what = (f"(since {rec.get('since')}, stage={rec.get('stage')}, shard {rec.get('shard')} of "
                f"{rec.get('num_shards')}): {rec.get('command') or '?'}")  # fmt: skip
        if host == self.host:
            return (f"{root} is being written by another run: pid {pid} on this host {host} {what}. That process is "
                    "running: wait for it to end or stop it (break_lock=true does not break the lock of a live "
                    f"process on this host). Lock file: {path}")  # fmt: skip
        age = _age(rec)
        if age is None:
            beat = "no heartbeat (written by an older version); it does not expire"
        elif self.expiry_s is None:
            beat = f"heartbeat {age:.0f}s ago; it does not expire (lock_expiry_s=null)"
        else:
            beat = f"heartbeat {age:.0f}s ago; it expires in {max(0.0, self.expiry_s - age):.0f}s"
        return (f"{root} is being written by another run {what}: held by pid {pid} on host {host}, {beat}, or "
                f"re-run with break_lock=true if that run is gone. Lock file: {path}")  # fmt: skip

    def release(self) -> None:
        self._stop.set()
        if self._beater is not None and self._beater is not threading.current_thread():
            self._beater.join()
            self._beater = None
        if self.held:
            if self._mine(self._read(self.path)):  # a lock taken over by another run is that run's now
                self.path.unlink(missing_ok=True)
            self.held = False

    def __enter__(self) -> DatasetLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()
