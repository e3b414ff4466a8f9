"""lightning_module.studies.set_gaps: paired accuracy gaps between two trained modality sets."""

import json

import numpy as np
import pandas as pd
import pytest

from lightning_module.baselines import cluster_bootstrap
from lightning_module.studies import set_gaps


def _run(folder, name, fold, pred, n=100):
    folder.mkdir(parents=True)
    (folder / "metrics.json").write_text(json.dumps({"modality": name, "fold": fold, "n_samples": n}))
    pred.to_csv(folder / "predictions.csv", index=False)


def _sweep(tmp_path, flip_label=False):
    rng = np.random.default_rng(0)
    rows = []
    for fold in range(2):
        for i in range(40):
            rows.append(dict(sample_id=100 * fold + i, object_id=f"obj{i % 5}", label=int(rng.random() < 0.5),
                             split="known"))
    base = pd.DataFrame(rows)
    # "with" is right on every row, "without" wrong on the rows of obj0 and obj1 (32 of 80)
    right = base.assign(prob=base["label"].astype(float))
    wrong_obj = base["object_id"].isin(["obj0", "obj1"])
    without = base.assign(prob=np.where(wrong_obj, 1.0 - base["label"], base["label"]).astype(float))
    if flip_label:
        without["label"] = 1 - without["label"]
    for fold in range(2):
        _run(tmp_path / f"a{fold}", "touch_left_force", fold, right[base.sample_id // 100 == fold])
        _run(tmp_path / f"b{fold}", "force", fold, without[base.sample_id // 100 == fold])
    # a smaller budget of "force" that must be ignored
    _run(tmp_path / "small", "force", 0, right[base.sample_id // 100 == 0], n=50)
    return tmp_path, base, wrong_obj


def test_gap_is_paired_on_shared_rows_at_the_largest_budget(tmp_path):
    root, base, wrong_obj = _sweep(tmp_path)
    sets = set_gaps.load_sweep(root)
    g = set_gaps.gap(sets["touch_left_force"], sets["force"], "known")
    assert g["rows"] == 80 and g["objects"] == 5
    assert g["with"] == 1.0 and g["without"] == pytest.approx(1 - wrong_obj.mean())
    assert g["gap"] == pytest.approx(wrong_obj.mean())
    # the interval resamples whole objects: the gap is 1 on two objects' rows and 0 on the rest
    assert (g["lo"], g["hi"]) == cluster_bootstrap(wrong_obj.to_numpy(float), base["object_id"].to_numpy())
    assert g["lo"] < g["gap"] < g["hi"]
    assert set_gaps.gap(sets["touch_left_force"], sets["force"], "unknown") is None


def test_different_labels_are_refused(tmp_path):
    root, _, _ = _sweep(tmp_path, flip_label=True)
    sets = set_gaps.load_sweep(root)
    with pytest.raises(ValueError, match="disagree on labels"):
        set_gaps.gap(sets["touch_left_force"], sets["force"], "known")


def test_cli_names_a_missing_set(tmp_path, capsys):
    root, _, _ = _sweep(tmp_path)
    with pytest.raises(SystemExit):
        set_gaps.main([str(root), "--pair", "vision:force"])
    assert "no runs of ['vision']" in capsys.readouterr().err
    assert set_gaps.main([str(root), "--pair", "touch_left_force:force"]) == 0
    assert "+40.0" in capsys.readouterr().out
