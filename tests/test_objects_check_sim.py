"""`python -m maniskill_tactile.check`'s trial grasps are a collection's first attempts: the same outcome
(kept with its label, or the reject reason) for every attempt, because both run the collection's attempt backend
with its seeds, chunks and episode config."""

from __future__ import annotations

import csv
from collections import Counter

import pytest
from hydra import compose, initialize_config_dir

from maniskill_tactile import CONFIG_DIR, check
from maniskill_tactile.collect import collect
from maniskill_tactile.dataset.index import read_index
from maniskill_tactile.dataset.layout import shards_dir

pytestmark = pytest.mark.sim

OBJECT = "037_scissors"  # a stand-in whose attempts are both kept and rejected
ATTEMPTS = 4


@pytest.fixture
def isolated(tmp_path, monkeypatch):
    monkeypatch.setenv("MST_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("MS_ASSET_DIR", str(tmp_path / "no_maniskill"))
    monkeypatch.delenv("MST_YCB_ROOT", raising=False)


def collection_outcomes(out) -> tuple[Counter, int]:
    outcomes = Counter()
    for path in shards_dir(out).glob("*.rejected.csv"):
        with path.open() as f:
            outcomes.update(row["reason"] for row in csv.DictReader(f))
    index = read_index(out)
    outcomes["kept"] += len(index)
    return outcomes, int(index["label"].sum())


def test_check_trials_give_a_collections_outcomes(tmp_path, isolated):
    [res] = check.main([f"proxy:{OBJECT}", "--attempts", str(ATTEMPTS), "--png", str(tmp_path / "check.png")])
    assert res.attempts == ATTEMPTS and not res.error

    out = tmp_path / "data"
    overrides = [
        f"out={out}", f"objects.ids=[{OBJECT}]", "objects.source=proxy", "selection.enabled=false",
        "selection.fixed_scale=default", f"collection.valid_per_object={ATTEMPTS}",
        f"collection.max_attempts_per_object={ATTEMPTS}", "num_samples=null", "progress=false",
    ]
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base=None):
        collect(compose("collect", overrides=overrides), command="pytest")
    outcomes, successes = collection_outcomes(out)
    assert sum(outcomes.values()) == ATTEMPTS
    assert outcomes == res.outcomes
    assert successes == res.successes
