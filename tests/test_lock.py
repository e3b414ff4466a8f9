"""The collection lock across hosts (issue 33): another host's lock refuses while its heartbeat is fresh, expires
after ``lock_expiry_s``, and ``break_lock=true`` takes it over; a live process of this host is never broken."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import pytest
from test_collect import conf_dir, tiny_cfg  # noqa: F401  (rootdir import; conf_dir: a fixture)

from maniskill_tactile.collect import collect
from maniskill_tactile.collect.lock import DatasetLock, DatasetLockedError
from maniskill_tactile.collect.settings import ConfigError


def plant(out: Path, host: str = "node-17", beat_ago: float = 5.0, stage: str = "all") -> Path:
    """The lock file a job on ``host`` left behind (or still refreshes), its last heartbeat ``beat_ago`` s ago."""
    lock = DatasetLock(out, stage=stage, command="python -m maniskill_tactile.collect out=/shared/ds")
    lock.record.update(pid=4242, host=host, start="123", heartbeat=time.time() - beat_ago)
    lock.dir.mkdir(parents=True, exist_ok=True)
    lock.path.write_text(json.dumps(lock.record))
    return lock.path


def test_another_hosts_fresh_lock_refuses_and_says_when_it_expires(tmp_path):
    path = plant(tmp_path, beat_ago=100.0)
    with pytest.raises(DatasetLockedError, match=r"held by pid 4242 on host node-17, heartbeat 100s ago; it "
                       r"expires in 500s, or re-run with break_lock=true if that run is gone") as e:  # fmt: skip
        DatasetLock(tmp_path, expiry_s=600).acquire()
    assert str(path) in str(e.value)
    assert json.loads(path.read_text())["pid"] == 4242  # left alone
    assert not list(path.parent.glob(".*"))  # and no private file of the refused run left behind
    with pytest.raises(DatasetLockedError, match="does not expire"):
        DatasetLock(tmp_path, expiry_s=None).acquire()


def test_another_hosts_expired_lock_is_taken_over_with_a_log_line(tmp_path, caplog):
    path = plant(tmp_path, beat_ago=700.0)
    with caplog.at_level(logging.WARNING), DatasetLock(tmp_path, expiry_s=600) as lock:
        assert json.loads(path.read_text())["token"] == lock.record["token"]
    assert "taking over the stale lock" in caplog.text and "node-17, heartbeat 700s ago" in caplog.text
    assert not path.exists()  # released


def test_break_lock_takes_over_a_fresh_lock_of_another_host(tmp_path, caplog):
    path = plant(tmp_path, beat_ago=1.0)
    merge = plant(tmp_path, beat_ago=1.0, stage="merge")  # a second, conflicting job of that host
    with caplog.at_level(logging.WARNING), DatasetLock(tmp_path, break_lock=True) as lock:
        assert json.loads(path.read_text())["token"] == lock.record["token"]
        assert not merge.exists()
    assert caplog.text.count("break_lock=true: breaking the lock of pid 4242 on host node-17") == 2


def test_break_lock_never_breaks_a_live_process_of_this_host(tmp_path):
    with DatasetLock(tmp_path, command="the other run") as held:
        with pytest.raises(DatasetLockedError, match="on this host .*That process is running.*does not break"):
            DatasetLock(tmp_path, break_lock=True).acquire()
        assert json.loads(held.path.read_text())["token"] == held.record["token"]


def test_the_heartbeat_advances_while_a_run_holds_the_lock(tmp_path):
    with DatasetLock(tmp_path, heartbeat_s=0.05) as lock:
        first = json.loads(lock.path.read_text())["heartbeat"]
        deadline = time.time() + 2.0
        while json.loads(lock.path.read_text())["heartbeat"] == first:
            assert time.time() < deadline, "no heartbeat within 2 s at heartbeat_s=0.05"
            time.sleep(0.02)
        assert json.loads(lock.path.read_text())["token"] == lock.record["token"]
    assert not lock.path.exists() and not lock._beater  # released, the thread joined
    assert not list(lock.dir.glob(".*"))  # no heartbeat temp file left behind


def test_a_lock_taken_over_meanwhile_is_not_removed_by_its_old_holder(tmp_path, caplog):
    lock = DatasetLock(tmp_path, heartbeat_s=0.05)
    with caplog.at_level(logging.ERROR), lock:
        plant(tmp_path)  # another host broke ours (break_lock=true there) and holds the folder now
        deadline = time.time() + 2.0
        while lock.held:
            assert time.time() < deadline, "the heartbeat did not notice the take-over"
            time.sleep(0.02)
    assert json.loads(lock.path.read_text())["pid"] == 4242  # theirs, kept
    assert "was taken over by another run" in caplog.text


def test_collect_passes_break_lock_and_checks_the_lock_options(conf_dir, tmp_path):  # noqa: F811
    out = tmp_path / "ds"
    plant(out)
    with pytest.raises(DatasetLockedError, match="node-17, heartbeat"):
        collect(tiny_cfg(conf_dir, out, "stage=select"))
    collect(tiny_cfg(conf_dir, out, "stage=select", "break_lock=true"))
    assert not list((out / "meta" / "locks").glob("*.lock"))
    for override, key in (("lock_expiry_s=0", "lock_expiry_s"), ("break_lock=yes", "break_lock")):
        with pytest.raises(ConfigError, match=rf"{key}=.* is invalid"):
            collect(tiny_cfg(conf_dir, tmp_path / "never", override))
    assert not (tmp_path / "never").exists()
