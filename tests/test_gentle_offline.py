"""lightning_module.studies.gentle_offline: the any-grasp force rule replayed on a deployable run's squeeze-test lifts."""

import gzip
import json

import pytest

from lightning_module.studies import gentle_offline as go

LEVELS = [1.0, 2.0, 4.0]


def _episode(level_labels, prob_grasp0, strongest, factor=None):
    """One deployable episode of 2 grasps x 3 levels; grasp 1's probabilities are never used by the rule."""
    prob = list(prob_grasp0) + [0.99, 0.99, 0.99]
    e = {"probability": prob, "first_grasp_level_labels": level_labels, "strongest_fixed_label": strongest,
         "hold_force": LEVELS * 2}
    if factor is not None:
        e["factor_probability"] = [list(factor) + [0.5] * 3, [1.0] * 6]
    return e


def test_replay_takes_the_first_level_the_rule_trusts_and_scores_it_against_strongest_fixed():
    result = {"hold_forces": LEVELS, "factors": ["checkpoint", "object_force"], "splits": {"known": {"per_object": {
        # a: trusted at 2 N where it holds from 2 N; b: trusted at 1 N where it only holds at 4 N (a loss)
        "a": {"episodes_detail": [_episode([0, 1, 1], [0.3, 0.9, 0.95], 1, factor=[0.3, 0.3, 0.3])]},
        "b": {"episodes_detail": [_episode([0, 0, 1], [0.85, 0.9, 0.95], 1, factor=[0.1, 0.2, 0.9])]},
    }}}}  # fmt: skip
    r = go.replay_deployable(result, taus=(0.8, 0.99))["known"]
    assert r["episodes"] == 2 and r["strongest"] == 1.0 and r["squeezed"] == 1.0 and r["oracle"] == 1.0
    assert r["gentlest"] == pytest.approx((2.0 + 4.0) / 2)
    success, force, gain, lo, hi = r["rules"]["predictor"][0.8]
    assert (success, force, gain) == (0.5, pytest.approx(1.5), -0.5) and lo <= gain <= hi
    # tau above every probability: the strongest level, as the squeezed-strongest arm
    assert r["rules"]["predictor"][0.99][:3] == (1.0, pytest.approx(4.0), 0.0)
    # each factor alone: the checkpoint's trusts a only at its top level, b at 4 N; the other factor trusts all at 1 N
    assert r["rules"]["checkpoint"][0.8][:2] == (1.0, pytest.approx(4.0))
    assert r["rules"]["object_force"][0.8][:2] == (0.0, pytest.approx(1.0))


def test_replay_names_a_run_without_squeeze_test_lifts():
    result = {"hold_forces": LEVELS, "splits": {"known": {"per_object": {"a": {"episodes_detail": [
        {"probability": [0.5] * 6, "strongest_fixed_label": 1, "hold_force": LEVELS * 2}]}}}}}
    with pytest.raises(ValueError, match="first_grasp_level_labels"):
        go.replay_deployable(result)


def test_pooled_runs_replay_as_one():
    def run(labels):
        return {"hold_forces": LEVELS, "splits": {"known": {"per_object": {
            "a": {"episodes_detail": [_episode(labels, [0.9, 0.9, 0.9], 1)]}}}}}  # fmt: skip

    both = go.pooled([run([1, 1, 1]), run([0, 1, 1])])
    r = go.replay_deployable(both, taus=(0.8,))["known"]
    assert r["episodes"] == 2 and r["rules"]["predictor"][0.8][:2] == (0.5, pytest.approx(1.0))
    # runs with different predictors: their own P mean nothing pooled, so only rules are replayed
    mixed = go.pooled([run([1, 1, 1]), {**run([0, 1, 1]), "baseline": "object_force"}])
    assert mixed["mixed_predictors"] and go.replay_deployable(mixed, taus=(0.8,))["known"]["rules"] == {}
    with pytest.raises(ValueError, match="different hold_forces"):
        go.pooled([run([1, 1, 1]), {**run([1, 1, 1]), "hold_forces": [1.0, 8.0]}])


def test_a_force_rule_replays_from_the_stored_object_forces_and_levers():
    from lightning_module.baselines import ObjectForceRule
    from lightning_module.predictor import ObjectForcePredictor

    # one object; P = sigmoid(-1 + 4 ln F - 400 * lever): at lever 0 trusted (tau 0.8) from 2 N, at 1 cm not below
    # the top level; the far grasp only holds at the top level, so only the rule that reads the lever keeps it
    coef = {"a": (-1.0, 4.0)}
    lever_rule = ObjectForcePredictor(ObjectForceRule(coef=coef, pooled=(0.0, 0.0), lever=(-400.0, 0.0)))
    plain_rule = ObjectForcePredictor(ObjectForceRule(coef=coef, pooled=(0.0, 0.0)))
    near = {**_episode([0, 1, 1], [0.0] * 3, 1), "grasp_lever": [0.0] * 6}
    far = {**_episode([0, 0, 1], [0.0] * 3, 1), "grasp_lever": [0.01] * 6}
    result = {"hold_forces": LEVELS, "splits": {"known": {"per_object": {"a": {"episodes_detail": [near, far]}}}}}
    r = go.replay_deployable(result, taus=(0.8,), rules={"object_lever": lever_rule, "object_force": plain_rule})
    rules = r["known"]["rules"]
    assert rules["object_lever"][0.8][:3] == (1.0, pytest.approx(3.0), 0.0)  # 2 N and 4 N, both held
    assert rules["object_force"][0.8][:3] == (0.5, pytest.approx(2.0), -0.5)  # 2 N for both: the far one drops
    assert rules["predictor"][0.8][:2] == (1.0, pytest.approx(4.0))  # the run's P 0: the top level
    old = {"hold_forces": LEVELS, "splits": {"known": {"per_object": {"a": {"episodes_detail": [
        _episode([0, 1, 1], [0.0] * 3, 1)]}}}}}  # fmt: skip
    with pytest.raises(ValueError, match="grasp_lever"):
        go.replay_deployable(old, taus=(0.8,), rules={"object_lever": lever_rule})
    assert go.replay_deployable(old, taus=(0.8,), rules={"object_force": plain_rule})["known"]["rules"][
        "object_force"][0.8][:2] == (1.0, pytest.approx(2.0))  # the plain rule replays on runs without levers


def test_a_rule_also_replays_closing_straight_at_its_force_where_the_run_closed_at_every_level():
    from lightning_module.baselines import ObjectForceRule
    from lightning_module.predictor import ObjectForcePredictor

    # trusted (tau 0.8) from 2 N; on the squeeze path the grasp holds only at the top level, closed straight from 2 N
    rule = ObjectForcePredictor(ObjectForceRule(coef={"a": (-1.0, 4.0)}, pooled=(0.0, 0.0)))
    e = {**_episode([0, 0, 1], [0.0] * 3, 1), "first_grasp_direct_labels": [0, 1, 1]}
    result = {"hold_forces": LEVELS, "splits": {"known": {"per_object": {"a": {"episodes_detail": [e]}}}}}
    r = go.replay_deployable(result, taus=(0.8,), rules={"object_force": rule})["known"]
    assert r["rules"]["object_force"][0.8][:3] == (0.0, pytest.approx(2.0), -1.0)  # squeezed to 2 N: drops
    assert r["rules"]["object_force, direct close"][0.8][:3] == (1.0, pytest.approx(2.0), 0.0)  # closed at 2 N
    assert (r["direct_oracle"], r["direct_gentlest"]) == (1.0, pytest.approx(2.0)) and r["gentlest"] == 4.0


def test_the_touch_gate_squeezes_on_where_the_pads_read_far_above_the_level():
    from lightning_module.baselines import ForceTable
    from lightning_module.predictor import ForceTablePredictor

    table = ForceTablePredictor(ForceTable(level={"a": 2.0}, strongest=4.0))  # a: 2 N at any tau

    def ep(direct_pads, direct, squeezed_on, path_read, path_labels):
        return {**_episode(path_labels, [0.0] * 3, direct[-1]), "first_grasp_direct_labels": direct,
                "first_grasp_direct_pad_forces": direct_pads, "first_grasp_direct_squeezed_labels": squeezed_on,
                "mean_pad_force": [1.0, path_read, 4.0] + [1.0, 2.0, 4.0]}

    clean = ep([[1, 1], [2.1, 1.9], [4, 4]], [0, 1, 1], [1, 1, 1], 2.0, [0, 1, 1])  # reads its level: lifted at 2 N
    # pinned: 2 N commanded, the pads read 1 and 5 N (mean 3 > 1.3 x 2): squeezed on to 4 N it holds, at 2 N it drops
    pinned = ep([[1, 1], [1.0, 5.0], [4, 4]], [0, 0, 1], [1, 1, 1], 2.7, [0, 0, 1])
    result = {"hold_forces": LEVELS, "splits": {"known": {"per_object": {"a": {"episodes_detail": [clean, pinned]}}}}}
    r = go.replay_deployable(result, taus=(0.9,), rules={"force_table": table}, touch_gate=1.3)["known"]["rules"]
    assert r["force_table, direct close"][0.9][:3] == (0.5, pytest.approx(2.0), -0.5)
    assert r["force_table, direct close, touch gate 1.3"][0.9][:3] == (1.0, pytest.approx(3.0), 0.0)
    # along the squeeze test the reading is the capture's: 2.7 N > 2.6 N goes on to the last capture, which holds
    assert r["force_table"][0.9][:2] == (0.5, pytest.approx(2.0))
    assert r["force_table, touch gate 1.3"][0.9][:2] == (1.0, pytest.approx(3.0))
    # a gate of 1.4 (2.8 N) lets the squeeze test's 2.7 N through, the straight close's 3 N not
    r = go.replay_deployable(result, taus=(0.9,), rules={"force_table": table}, touch_gate=1.4)["known"]["rules"]
    assert r["force_table, touch gate 1.4"][0.9][0] == 0.5 and r["force_table, direct close, touch gate 1.4"][0.9][0] == 1.0
    # a run made before the straight closes stored their readings: the direct gate is named as missing, not faked
    for e in (clean, pinned):
        del e["first_grasp_direct_pad_forces"]
    out = go.replay_deployable(result, taus=(0.9,), rules={"force_table": table}, touch_gate=1.3)["known"]
    assert out["no_direct_touch_gate"] and "force_table, direct close, touch gate 1.3" not in out["rules"]


def _direct_run(tmp_path, name, per_object):
    """A direct_levels=true deployable run's JSON: {object: [straight-close labels per level, ...]}."""
    def ep(labels):  # the pads read each level (no touch gate fires); squeezed on to the top level as held there
        return {**_episode(labels, [0.0] * 3, labels[-1]), "first_grasp_direct_labels": labels, "grasp_lever": [0.0] * 6,
                "first_grasp_direct_pad_forces": [[f, f] for f in LEVELS], "mean_pad_force": LEVELS * 2,
                "first_grasp_direct_squeezed_labels": [labels[-1]] * len(LEVELS)}

    result = {"hold_forces": LEVELS, "splits": {"known": {"per_object": {
        o: {"episodes_detail": [ep(x) for x in eps]} for o, eps in per_object.items()}}}}  # fmt: skip
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(result))
    return path


def test_the_force_table_takes_each_objects_lowest_level_that_never_dropped_what_the_strongest_held():
    from lightning_module.baselines import fit_force_table

    ids = ["a", "a", "b", "b", "c"]
    labels = [[0, 1, 1], [1, 1, 1],  # a: every grasp held from 2 N
              [0, 1, 1], [0, 0, 1],  # b: one grasp held at 4 N only, so 2 N would lose it
              [1, 0, 0]]  # c: the strongest level dropped it; a lower one that holds is no loss against it
    table = fit_force_table(ids, [LEVELS] * 5, labels)
    assert table.level == {"a": 2.0, "b": 4.0, "c": 1.0} and table.strongest == 4.0
    assert table.level_of(["b", "unseen", b"a"]).tolist() == [4.0, 4.0, 2.0]  # no row: the strongest level
    with pytest.raises(ValueError, match="ascending"):
        fit_force_table(["a"], [[2.0, 1.0, 4.0]], [[1, 1, 1]])
    with pytest.raises(ValueError, match=r"\[E, L\]"):
        fit_force_table(["a", "b"], [LEVELS], [[1, 1, 1]])


def test_rules_fit_on_deployable_straight_closes_and_replay_from_the_command_line(tmp_path, capsys):
    from lightning_module.predictor import ForceTablePredictor, ObjectForcePredictor, straight_closes
    from maniskill_tactile import keys

    one = _direct_run(tmp_path, "one", {"a": [[0, 1, 1], [0, 1, 1]], "b": [[0, 0, 1]]})
    two = _direct_run(tmp_path, "two", {"a": [[0, 1, 1]], "b": [[0, 1, 1]]})
    closes = straight_closes(str(tmp_path / "*.json"))
    assert closes["object_id"].tolist() == ["a", "a", "b", "a", "b"] and closes["label"].shape == (5, 3)
    assert closes["force"].tolist() == [LEVELS] * 5
    table = ForceTablePredictor.from_deployable([one, two])
    assert table.table.level == {"a": 2.0, "b": 4.0}
    batch = {keys.OBJECT_ID: ["a", "a", "b", "z"], keys.HOLD_FORCE: [1.0, 2.0, 2.0, 4.0]}
    assert table.predict(batch).tolist() == [0.0, 1.0, 0.0, 1.0]
    rule = ObjectForcePredictor.from_deployable(str(one))  # the logistic fit: a holds from 2 N, b only at 4 N
    p = rule.predict({keys.OBJECT_ID: ["a", "a", "b"], keys.HOLD_FORCE: [1.0, 4.0, 1.0]})
    assert p[1] > 0.5 > p[0] and p[2] < 0.5
    with pytest.raises(ValueError, match="names no deployable run's JSON"):
        straight_closes(str(tmp_path))
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"hold_forces": LEVELS, "splits": {"known": {"per_object": {
        "a": {"episodes_detail": [_episode([0, 1, 1], [0.0] * 3, 1)]}}}}}))  # fmt: skip
    with pytest.raises(ValueError, match="first_grasp_direct_labels"):
        straight_closes(old)
    seeded = json.loads(one.read_text())
    for i, e in enumerate(seeded["splits"]["known"]["per_object"]["a"]["episodes_detail"]):
        e["seed"] = 100 + i
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "copy.json").write_text(json.dumps(seeded))
    (tmp_path / "docs.json").write_text(json.dumps(seeded))  # the same run in two places
    with pytest.raises(ValueError, match=r"docs.json repeats episode 100 of a from .*copy.json"):
        straight_closes([tmp_path / "runs" / "copy.json", tmp_path / "docs.json"])
    with pytest.raises(ValueError, match="repeats episode 100 of a"):
        straight_closes([tmp_path / "docs.json"] * 2)
    assert len(straight_closes(f"{one},{tmp_path / 'runs' / '*.json'}")["label"]) == 6  # globs joined by commas

    for bad in (["--touch-gate", "1.3"], ["--rule", f"force_table={one}", "--touch-gate", "0.9"]):
        with pytest.raises(SystemExit):
            go.main(["--deployable", str(two), *bad])  # a gate goes with a rule, and reads above the level
    capsys.readouterr()
    assert go.main(["--deployable", str(two), "--rule", f"force_table={one}"]) == 0
    out = capsys.readouterr().out
    # closing straight at the table's levels (a 2 N, b 4 N) holds both of run two's grasps at 3 N mean
    assert "force_table, direct close tau any: 1.000 at 3.00 N (+0.0" in out
    assert go.main(["--leave-one-out", "object_force", "--deployable", str(one), "--deployable", str(two)]) == 0
    assert "pooled: tau 0.4" in capsys.readouterr().out
    # the table left out: run one's fit (a 2 N, b 4 N) holds both of run two's grasps; run two's (a, b 2 N) drops b
    assert go.main(["--leave-one-out", "force_table", "--deployable", str(one), "--deployable", str(two)]) == 0
    out = capsys.readouterr().out
    assert f"{two}: tau any: 1.000 at 3.00 N (+0.0)" in out and f"{one}: tau any: 0.667 at 2.00 N (-33.3)" in out
    # with the touch gate: run one's b grasp read pinned (1 and 5 N at 2 N) and, squeezed on to 4 N, held
    pinned = json.loads(one.read_text())
    pinned["splits"]["known"]["per_object"]["b"]["episodes_detail"][0]["first_grasp_direct_pad_forces"][1] = [1, 5]
    one.write_text(json.dumps(pinned))
    assert go.main(["--leave-one-out", "force_table", "--touch-gate", "1.3", "--deployable", str(one),
                    "--deployable", str(two)]) == 0
    out = capsys.readouterr().out
    assert "with the touch gate 1.3" in out and f"{one}: tau any: 1.000 at 2.67 N (+0.0)" in out
    with pytest.raises(SystemExit):
        go.main(["--deployable", str(two), "--rule", "object_guess=x"])


def test_gzip_compressed_runs_and_rule_sources_replay_as_the_plain_ones(tmp_path, capsys):
    plain, packed = tmp_path / "plain", tmp_path / "packed"
    plain.mkdir()
    packed.mkdir()
    for name, eps in (("one", {"a": [[0, 1, 1], [0, 1, 1]], "b": [[0, 0, 1]]}), ("two", {"a": [[0, 1, 1]], "b": [[0, 1, 1]]})):
        with gzip.open(packed / f"{name}.json.gz", "wt") as f:
            f.write(_direct_run(plain, name, eps).read_text())
    printed = []
    for folder, suffix in ((plain, ".json"), (packed, ".json.gz")):
        one, two = str(folder / f"one{suffix}"), str(folder / f"two{suffix}")
        assert go.main(["--deployable", two, "--rule", f"force_table={folder / ('*' + suffix)}",
                        "--rule", f"object_force={one}", "--touch-gate", "1.3"]) == 0
        assert go.main(["--deployable", one, "--deployable", two, "--pool", "--rule", f"object_lever={one},{two}"]) == 0
        assert go.main(["--leave-one-out", "force_table", "--deployable", one, "--deployable", two]) == 0
        printed.append(capsys.readouterr().out.replace(str(folder), "DIR").replace(suffix, ".EXT"))
    assert printed[0] == printed[1] and "force_table, direct close tau any: 1.000 at 3.00 N" in printed[0]
    # an error in a compressed source names that file, not the copy it was read from
    old = {"hold_forces": LEVELS, "splits": {"known": {"per_object": {"a": {"episodes_detail": [
        _episode([0, 1, 1], [0.0] * 3, 1)]}}}}}  # fmt: skip
    with gzip.open(packed / "old.json.gz", "wt") as f:
        json.dump(old, f)
    with pytest.raises(SystemExit, match=r"packed/old\.json\.gz: episode None of a lacks first_grasp_direct_labels"):
        go.main(["--deployable", str(packed / "two.json.gz"), "--rule", f"force_table={packed / 'old.json.gz'}"])


def test_help_says_what_the_study_answers(capsys):
    with pytest.raises(SystemExit) as exit_:
        go.main(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert exit_.value.code == 0 and "How gently can grasp selection grip?" in out and "--deployable" in out


def test_a_force_table_needs_deployable_runs_to_fit_on():
    from maniskill_tactile.grasp_selection.config import SelectionConfig

    with pytest.raises(ValueError, match="force_rule.source"):
        SelectionConfig(force_rule={"kind": "force_table"}, dataset="d")
    with pytest.raises(ValueError, match="give force_rule.kind"):
        SelectionConfig(checkpoint="m.ckpt", force_rule={"source": "r/*.json"})
    rule = SelectionConfig(force_rule={"kind": "force_table", "source": "r/*.json"}, dataset="d").force_rule
    assert rule.source == "r/*.json"
