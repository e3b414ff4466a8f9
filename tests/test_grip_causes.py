"""lightning_module.studies.grip_causes: the lever arm of the centre of mass and the one-parameter force / mass rule."""

import math

import numpy as np
import pytest

from lightning_module import baselines as bl
from lightning_module.studies import grip_causes as gc


def test_lever_arm_is_the_horizontal_distance_from_the_com_to_the_closing_line():
    identity = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    grasp = np.array([0.0, 0.0, 0.05, 0.0, 0.05, 1.0])  # closing along world x through the origin
    assert gc.lever_arm(grasp, identity, np.array([0.03, 0.0, 0.02])) == pytest.approx(0.0)  # on the line
    assert gc.lever_arm(grasp, identity, np.array([0.03, 0.012, 0.02])) == pytest.approx(0.012)
    # the object turned 90 degrees about z: its local x offset now lies across the closing line
    turned = np.array([0.0, 0.0, 0.0, math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])
    assert gc.lever_arm(grasp, turned, np.array([0.02, 0.0, 0.0])) == pytest.approx(0.02)
    # a grasp at yaw 90 degrees closes along y: an x offset is its full lever arm
    along_y = np.array([0.0, 0.0, 0.05, math.pi / 2, 0.05, 1.0])
    assert gc.lever_arm(along_y, identity, np.array([0.015, 0.03, 0.0])) == pytest.approx(0.015)


def test_force_per_mass_threshold_separates_a_coulomb_outcome():
    rng = np.random.default_rng(0)
    ratio = rng.uniform(1.0, 20.0, 500)  # N/kg
    label = (ratio >= 6.5).astype(int)  # two pads of mu = 0.75 hold when F / m >= g / (2 mu) = 6.54
    c, acc = bl.fit_threshold(ratio, label)  # the one fit the study and the report share
    assert 6.5 <= c < 6.7 and acc == 1.0  # the smallest training ratio that held
    assert ((ratio >= c) == label).all()


def test_per_object_force_threshold_finds_thresholds_the_mass_rule_cannot():
    # two objects whose holding forces are not in proportion to their masses (both hold above 4 N: 7.8 N/kg for the
    # 0.514 kg sugar box, 133 N/kg for the 30 g spoon): one threshold per object separates both, one c x mass cannot
    # (c ~7.8 calls the spoon held from 0.23 N: ~39 % of its rows wrong)
    rng = np.random.default_rng(1)
    n = 300
    objects = np.array(["004_sugar_box"] * n + ["031_spoon"] * n)
    force = rng.uniform(0.1, 10.0, 2 * n)
    label = (force >= 4.0).astype(int)
    rows = {r.split("|")[1].strip(): float(r.split("|")[2]) for r in gc.physics_rule(
        {"object_id": objects, "label": label, "pad_force": force}) if r.startswith("| ") and "%" not in r}
    assert rows["per-object force threshold"] >= 99.0
    assert rows["force / mass rule"] < 90.0
    assert 45.0 <= rows["per-object majority"] <= 90.0


def test_the_lever_term_adds_what_the_lever_decides_within_an_object():
    # one object holding where F > 2 N * (1 + lever / 1 cm): force alone ranks its rows less well than with the lever
    rng = np.random.default_rng(2)
    n = 600
    force, lever = np.exp(rng.uniform(0.0, np.log(20.0), n)), rng.uniform(0.0, 20.0, n)  # N, mm
    objects = np.array(["a", "b"] * (n // 2))
    label = (force > 2.0 * (1 + lever / 10.0)).astype(int)
    rows = [r for r in gc.lever_rule_rows({"object_id": objects, "label": label, "hold_force": force,
                                           "visible_lever": lever}) if r.startswith("| ") and "AUROC" not in r]
    (plain_auc, plain_loss), (lever_auc, lever_loss) = [(float(r.split("|")[2]), float(r.split("|")[4])) for r in rows]
    assert lever_auc > plain_auc and lever_loss < 0.8 * plain_loss


def test_help_says_what_the_study_answers(capsys):
    with pytest.raises(SystemExit) as exit_:
        gc.main(["--help"])
    assert exit_.value.code == 0 and "physical causes decide a grasp" in " ".join(capsys.readouterr().out.split())


def test_force_bins_leave_the_lever_to_decide_and_count_the_objects_it_decides():
    # 14 objects, each held at 1-4x the force a centred grasp needs; a grasp holds where F > need x (1 + lever / 1 cm):
    # within a bin of F / need the lever decides, the print area (noise) does not, and every object has a mixed bin
    rng = np.random.default_rng(3)
    n, objs = 1400, [f"o{i:02d}" for i in range(14)]
    objects = np.array([objs[i % 14] for i in range(n)])
    need = np.array([0.5 + 0.3 * objs.index(o) for o in objects])
    hold = need * rng.uniform(1.0, 4.0, n)
    lever = rng.uniform(0.0, 20.0, n)  # mm
    label = (hold > need * (1 + lever / 10.0)).astype(int)
    f = {"object_id": objects, "label": label, "hold_force": hold, "pad_force": hold, "need_force": need,
         "lever_arm": lever, "print_area": rng.uniform(20, 200, n), "area_beyond_force": rng.normal(0, 1, n)}
    lines = gc.bin_rows(f)
    assert "**14 of 14**" in lines[1] and "multiples of the force a centred grasp needs" in lines[1]
    auc = {r.split("|")[1].strip(): float(r.split("|")[5]) for r in lines if r.startswith("| ") and "AUROC" not in r}
    assert auc["lever arm of the centre of mass (mm)"] < 0.2  # more lever: more drops
    assert 0.4 < auc["left print area (mm²)"] < 0.6
    # without a need force the bins are the object's quartiles: the same count
    del f["need_force"]
    assert "quartiles" in gc.bin_rows(f)[1] and "**14 of 14**" in gc.bin_rows(f)[1]
    # where force alone decides at a bin edge (3x the need), no bin holds both outcomes; inside a bin (2.5x) every
    # object's 2-3x bin does
    f["need_force"] = need
    f["label"] = (hold > 3.0 * need).astype(int)
    assert "**0 of 14**" in gc.bin_rows(f)[1]
    f["label"] = (hold > 2.5 * need).astype(int)
    assert "**14 of 14**" in gc.bin_rows(f)[1]


def test_the_study_reads_the_pose_stable_label_and_names_a_dataset_without_it(tmp_path):
    import h5py

    from lightning_module.fake_data import make_fake_dataset

    root = make_fake_dataset(tmp_path / "d", n_samples=24, n_unknown=0, side_size=(8, 8), tactile_size=(8, 8))
    with pytest.raises(SystemExit, match="no 'label_stable'.*label=stable"):
        gc.sample_features(root, "known", "stable")
    stable = {}
    for shard in sorted((root / "shards").glob("*.h5")):
        with h5py.File(shard, "a") as f:  # the pose-stable label: the lift label of the first half of the rows only
            s = f["label"][:] * (np.arange(len(f["label"])) < len(f["label"]) // 2)
            f.create_dataset(gc.LABEL_KEYS["stable"], data=s.astype(np.uint8))
            stable[shard.name] = s
    lift, pose = gc.sample_features(root, "known"), gc.sample_features(root, "known", "stable")
    want = np.concatenate([stable[k] for k in sorted(stable)])  # one shard here: index order is its row order
    assert pose["label"].tolist() == want.tolist() and pose["label"].sum() < lift["label"].sum()
