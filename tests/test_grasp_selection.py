"""Grasp selection by a predictor: candidate draws, the choice rule, exact state restore, the episode phases."""

import dataclasses
import math

import numpy as np
import pytest
import torch

import maniskill_tactile  # noqa: F401
from maniskill_tactile import keys
from maniskill_tactile.dataset.candidates import CandidateRecorder
from maniskill_tactile.dataset.index import objects_by_split, read_index
from maniskill_tactile.grasp.episode import (
    episode_sample,
    execute_grasp,
    lift_and_label,
    plan_grasp,
    reject_reasons,
    reset_episode,
    run_grasp_episode,
)
from maniskill_tactile.grasp.planner import AnalyticPlanner, Grasp, GraspPerturbation
from maniskill_tactile.grasp_selection.config import ForceRuleConfig, SelectionConfig
from maniskill_tactile.grasp_selection.online import candidate_grasps, evaluate_selection, select_grasps
from maniskill_tactile.grasp_selection.results import gain_interval, margin_sweep, pool, replay
from maniskill_tactile.grasp_selection.rule import (
    SelectionResult,
    check_skip_reasons,
    choose,
    selectable_mask,
)

LIGHT_BOX = "box:60x30x60@0.1"
# small enough that the candidates around a centred grasp on the 30 mm faces mostly stay valid
CANDIDATES = GraspPerturbation(position_std=0.004, yaw_std=0.3, height_std=0.002, seed=5)


def _grasp(b=2):
    return Grasp(
        center=torch.tensor([[0.01, -0.02, 0.04]] * b),
        yaw=torch.zeros(b),
        height=torch.full((b,), 0.06),
        width=torch.full((b,), 0.04),
        quality=torch.ones(b),
    )


def test_candidates_are_seeded_and_start_with_the_first_choice():
    first = _grasp()
    a = candidate_grasps(first, 4, CANDIDATES, [1, 2])
    b = candidate_grasps(first, 4, CANDIDATES, [1, 2])
    assert len(a) == 4 and a[0] is first
    arr = torch.stack([g.as_array() for g in a])  # [K,B,6]
    torch.testing.assert_close(arr, torch.stack([g.as_array() for g in b]))
    assert len({tuple(x) for x in arr[:, 0, :4].tolist()}) == 4  # K distinct candidates
    # sub-scene 1's draws depend on its own seed only
    c = candidate_grasps(_grasp(1), 4, CANDIDATES, [2])
    torch.testing.assert_close(arr[:, 1], torch.stack([g.as_array()[0] for g in c]))
    with pytest.raises(ValueError, match="k"):
        candidate_grasps(first, 0, CANDIDATES, [1, 2])


def test_choice_is_the_argmax_over_valid_candidates():
    prob = np.array([[0.2, 0.9, 0.5], [0.3, 0.1, 0.2], [0.4, 0.4, 0.1]])
    valid = np.array([[True, False, True], [False, False, False], [True, True, True]])
    score, chosen = choose(prob, valid)
    assert chosen.tolist() == [2, 0, 0]  # rejected 0.9 never chosen; all rejected -> raw argmax; tie -> first
    assert math.isinf(score[0, 1]) and score[0, 1] < 0
    np.testing.assert_array_equal(score[1], prob[1])
    # the filter-only baseline is the same rule on equal scores: the first valid candidate
    _, first_valid = choose(np.zeros((4, 3)), np.vstack([valid, [False, True, True]]))
    assert first_valid.tolist() == [0, 0, 0, 1]


def test_margin_sweep_replays_the_rule_on_recorded_episodes():
    ep = [  # first choice fails; candidate 1 holds and scores +0.15 above it; candidate 2 is invalid
        {"probability": [0.5, 0.65, 0.99], "label": [0, 1, 1], "valid": [True, True, False]},
        {"probability": [0.7, 0.75, 0.1], "label": [1, 0, 0], "valid": [True, True, True]},  # +0.05: a bad switch
    ]
    result = {"splits": {"known": {"per_object": {"a": {"episodes_detail": ep}}}}}
    sweep = margin_sweep(result, margins=(0.0, 0.1, 0.2))["known"]
    assert sweep == {0.0: 0.5, 0.1: 1.0, 0.2: 0.5}


def _ensemble_result():
    """Two episodes, K=3, two members who disagree; the run chose by their mean under the validity rule."""
    ep = [
        {"seed": 1, "label": [0, 1, 0], "reason": ["", "", ""], "valid": [True] * 3,
         "member_probability": [[0.6, 0.9, 0.1], [0.6, 0.1, 0.95]]},  # member 0 finds the held grasp
        {"seed": 2, "label": [1, 0, 1], "reason": ["", "", "one_finger"], "valid": [True, True, False],
         "member_probability": [[0.2, 0.8, 0.3], [0.7, 0.4, 0.99]]},  # member 1 keeps the held first choice
    ]  # fmt: skip
    for e in ep:
        e["probability"] = np.mean(e["member_probability"], 0).round(4).tolist()
        e["chosen"] = int(choose(np.array([e["probability"]]), np.array([e["valid"]]))[1][0])
    return {"k": 3, "margin": 0.0, "checkpoint": ["a.ckpt", "b.ckpt"],
            "splits": {"known": {"per_object": {"obj": {"episodes_detail": ep}}}, "unknown": {"per_object": {}}}}


def test_replay_answers_for_one_member_or_fewer_candidates():
    result = _ensemble_result()
    same = replay(result)  # the mean: [0.6, 0.5, 0.525] -> 0 (fails); [0.45, 0.6, -] -> 1 (fails)
    assert set(same["splits"]) == {"known"}  # no details for "unknown": left out
    assert [e["chosen"] for e in same["splits"]["known"]["per_object"]["obj"]["episodes_detail"]] == [0, 1]
    known = same["splits"]["known"]
    assert (known["planner_success"], known["predictor_success"], known["oracle_success"]) == (0.5, 0.0, 1.0)
    # member 0 alone: 1 (holds), 1 (fails); member 1 alone: 2 (fails), 0 (holds; its 0.99 is rejected)
    m0, m1 = (replay(result, member=m)["splits"]["known"] for m in (0, 1))
    assert (m0["predictor_success"], m0["chose_first_share"]) == (0.5, 0.0)
    assert (m1["predictor_success"], m1["chose_first_share"]) == (0.5, 0.5)
    assert replay(result, member=1)["checkpoint"] == "b.ckpt"
    from lightning_module.select_grasps import summary

    text = summary(same)  # the CLI's summary names each member's own gain on the same episodes
    assert "predictor=0.000  gain=-50.0 pp" in text
    assert "member 0 alone (replayed on these episodes): known=+0.0 pp  [a.ckpt]" in text
    # the first two candidates only: member 1 keeps the first choice both times
    k2 = replay(result, k=2, member=1)
    assert k2["k"] == 2 and k2["replay"] == {"k": 2, "member": 1, "margin": 0.0, "skip_reasons": list(keys.REJECT_REASONS)}
    assert [e["chosen"] for e in k2["splits"]["known"]["per_object"]["obj"]["episodes_detail"]] == [0, 0]
    assert (k2["splits"]["known"]["predictor_success"], k2["splits"]["known"]["oracle_success"]) == (0.5, 1.0)
    # member 1 may also choose one-finger grasps: its 0.99 in episode 1 (which also holds)
    loose = replay(result, member=1, skip_reasons=["missed"])["splits"]["known"]
    assert [e["chosen"] for e in loose["per_object"]["obj"]["episodes_detail"]] == [2, 2]
    assert loose["predictor_success"] == 0.5 and loose["chose_first_share"] == 0.0
    with pytest.raises(ValueError, match="k=4"):
        replay(result, k=4)
    with pytest.raises(ValueError, match="member=2"):
        replay(result, member=2)
    plain = {**result, "splits": {"known": {"per_object": {"obj": {"episodes_detail": [
        {k: v for k, v in e.items() if k != "member_probability"} for e in result["splits"]["known"]["per_object"]["obj"]["episodes_detail"]]}}}}}  # fmt: skip
    with pytest.raises(ValueError, match="member_probability"):
        replay(plain, member=0)


def test_skip_reasons_decide_which_rejected_candidates_may_be_chosen():
    reasons = [["", "one_finger", "missed"], ["missed", "disturbed", "missed"]]
    np.testing.assert_array_equal(selectable_mask(reasons), [[True, False, False], [False, False, False]])
    sel = selectable_mask(reasons, check_skip_reasons(["missed"]))
    np.testing.assert_array_equal(sel, [[True, True, False], [False, True, False]])
    prob = np.array([[0.2, 0.9, 0.95], [0.1, 0.3, 0.9]])
    assert choose(prob, sel)[1].tolist() == [1, 1]  # the one-finger / disturbed grasp, never the missed one
    assert choose(prob, selectable_mask(reasons))[1].tolist() == [0, 2]  # the validity rule: all rejected -> raw argmax
    assert check_skip_reasons(None) == keys.REJECT_REASONS
    with pytest.raises(ValueError, match="skip_reasons.*'slipped'"):
        check_skip_reasons(["missed", "slipped"])
    # the sweep replays the rule the result was made with
    ep = [{"probability": [0.2, 0.9], "label": [0, 1], "valid": [True, False], "reason": ["", "one_finger"]}]
    result = {"splits": {"known": {"per_object": {"a": {"episodes_detail": ep}}}}}
    assert margin_sweep(result, margins=(0.0,))["known"] == {0.0: 0.0}
    assert margin_sweep({**result, "skip_reasons": ["missed"]}, margins=(0.0,))["known"] == {0.0: 1.0}


def _recorded(seeds, k, b, label, reasons):
    """A SelectionResult as select_grasps(record=True) returns it: candidate j's rows carry j in their grasp."""
    samples = [
        {
            keys.GRASP: np.stack([np.full(6, 10.0 * i + j, np.float32) for i in range(b)]),
            keys.TACTILE_LEFT_RGB: np.full((b, 4, 3, 3), j, np.uint8),
            keys.SCALE: np.full(b, 0.7, np.float32),
            keys.OBJECT_ID: np.array(["obj"] * b),
            keys.SEED: np.array(seeds, np.int64),
            keys.LABEL: label[:, j].astype(np.uint8),
        }
        for j in range(k)
    ]
    z = np.zeros((b, k))
    return SelectionResult(seeds=list(seeds), object_id=["obj"] * b, candidates=np.zeros((b, k, 6)), probability=z,
                           score=z, reject_reason=reasons, chosen=np.zeros(b, int), label=label, samples=samples)


def test_candidate_recorder_writes_every_candidate_as_a_dataset(tmp_path):
    import h5py

    label = np.array([[1, 0, 1], [0, 0, 1], [1, 1, 1]], bool)
    reasons = [["", "missed", ""], ["one_finger", "", ""], ["", "", ""]]
    rec = CandidateRecorder(tmp_path / "cand")
    rec("known", "obj", _recorded([5, 6, 6], 3, 3, label, reasons), n=2)  # sub-scene 2 is padding: dropped
    rec("unknown", "obj", _recorded([7, 8, 8], 3, 3, label, reasons), n=1)
    rec.close()
    idx = read_index(tmp_path / "cand")
    assert len(idx) == 9 and idx["sample_id"].tolist() == list(range(9))
    assert idx["candidate"].tolist() == [0, 1, 2] * 3
    assert idx["seed"].tolist() == [5, 5, 5, 6, 6, 6, 7, 7, 7]
    assert idx["split"].tolist() == ["known"] * 6 + ["unknown"] * 3
    assert idx["label"].tolist() == [1, 0, 1, 0, 0, 1, 1, 0, 1]
    assert idx["reason"].fillna("").tolist() == ["", "missed", "", "one_finger", "", "", "", "missed", ""]
    for r in idx.itertuples():  # each index row points at its own episode and candidate
        with h5py.File(tmp_path / "cand" / r.shard) as f:
            i, j = divmod(int(f[keys.GRASP][r.row][0]), 10)
            assert (i, j) == ([5, 6].index(r.seed) if r.seed < 7 else 0, r.candidate)
            assert f[keys.LABEL][r.row] == r.label and f[keys.TACTILE_LEFT_RGB][r.row].max() == r.candidate
    with pytest.raises(FileExistsError, match="already holds a dataset"):
        CandidateRecorder(tmp_path / "cand")
    with pytest.raises(ValueError, match="record=True"):
        CandidateRecorder(tmp_path / "other")("known", "obj", SelectionResult([], [], *[np.zeros(1)] * 3, [], *[np.zeros(1)] * 2), 1)


def test_gain_interval_brackets_the_paired_gain():
    # 100 episodes: the pick holds where the first choice failed in 40, the reverse in 10, equal in 50 -> +0.3;
    # per-episode differences have sd sqrt(0.5 - 0.09) = 0.64, so the interval is about 0.3 +- 1.96 * 0.064
    eps = [{"label": [0, 1], "chosen": 1}] * 40 + [{"label": [1, 0], "chosen": 1}] * 10
    eps += [{"label": [1, 1], "chosen": 1}] * 50
    result = {"splits": {"known": {"per_object": {"a": {"episodes_detail": eps}}}, "unknown": {"per_object": {}}}}
    (lo, hi), = gain_interval(result).values()  # no details for "unknown": no interval
    half = 1.96 * np.sqrt(0.41 / 100)
    assert abs(lo - (0.3 - half)) < 0.03 and abs(hi - (0.3 + half)) < 0.03
    assert gain_interval(result) == gain_interval(result)  # seeded


def test_margin_keeps_the_first_choice_unless_a_candidate_clearly_beats_it():
    prob = np.array([[0.5, 0.55, 0.1], [0.5, 0.8, 0.1], [0.5, 0.55, 0.1]])
    valid = np.array([[True, True, True], [True, True, True], [False, True, True]])
    assert choose(prob, valid, margin=0.1)[1].tolist() == [0, 1, 1]  # +0.05 kept first; +0.3 moved; invalid first
    assert choose(prob, valid, margin=0.0)[1].tolist() == [1, 1, 1]


def test_objects_and_splits_come_from_the_dataset_index(tmp_path):
    rows = ["sample_id,object_id,scale,label,shard,row,seed,split"]
    rows += [
        f"{i},{o},{s},1,x.h5,{i},{i},{sp}"
        for i, (o, s, sp) in enumerate(
            [
                ("b_box", 0.7, "known"),
                ("a_can", 0.8, "known"),
                ("b_box", 0.7, "known"),
                ("c_cube", 0.6, "unknown"),
            ]
        )
    ]
    (tmp_path / "index.csv").write_text("\n".join(rows) + "\n")
    splits, scales = objects_by_split(read_index(tmp_path, check_shards=False))
    assert splits == {"known": ["a_can", "b_box"], "unknown": ["c_cube"]}
    assert scales == {"a_can": 0.8, "b_box": 0.7, "c_cube": 0.6}
    with pytest.raises(FileNotFoundError, match="index.csv"):
        read_index(tmp_path / "nope", check_shards=False)


# ------------------------------------------------------------------------------------------------ simulator
class YawPredictor:
    """P(success) a known function of the grasp it is shown: highest for the candidate with the largest yaw."""

    modalities: list[str] = []
    sign = 4.0

    def __init__(self):
        self.calls = []

    def predict(self, batch):
        assert keys.LABEL not in batch  # the label is not known before the lift
        self.calls.append(batch[keys.GRASP].copy())
        return 1.0 / (1.0 + np.exp(-self.sign * batch[keys.GRASP][:, 3]))


class NegYawPredictor(YawPredictor):
    """Highest for the smallest yaw: disagrees with YawPredictor."""

    sign = -4.0


@pytest.fixture(scope="module")
def light(make_task_env):
    e = make_task_env(LIGHT_BOX, side_camera_size=64)
    yield e
    e.close()


@pytest.mark.sim
def test_selection_lifts_the_predictors_argmax(light):
    pred = YawPredictor()
    r = select_grasps(light, pred, AnalyticPlanner(), [11], k=4, perturbation=CANDIDATES)
    assert r.candidates.shape == (1, 4, 6) and r.probability.shape == (1, 4)
    # the predictor was shown each candidate's own capture, in order
    np.testing.assert_allclose(np.concatenate(pred.calls)[:, 3], r.candidates[0, :, 3], atol=1e-6)
    valid = np.array([x == "" for x in r.reject_reason[0]])
    assert valid.sum() >= 2, r.reject_reason  # else the test would not tell an argmax from a default
    yaw = np.where(valid, r.candidates[0, :, 3], -np.inf)
    assert int(r.chosen[0]) == int(np.argmax(yaw))
    np.testing.assert_allclose(r.probability[0], 1 / (1 + np.exp(-4 * r.candidates[0, :, 3])), rtol=1e-5)
    assert r.label.shape == (1, 4) and r.label.dtype == bool
    # every arm is one of the candidates' own lifts
    assert r.predictor_label[0] == r.label[0, r.chosen[0]] and r.planner_label[0] == r.label[0, 0]
    assert r.filter_label[0] == r.label[0, int(np.argmax(valid))]
    assert r.oracle_label[0] == r.label[0].any() and r.random_success[0] == r.label[0].mean()
    assert r.samples is None  # rows are kept only with record=True


@pytest.mark.sim
def test_recorded_candidates_are_their_own_captures_and_lifts(light):
    r = select_grasps(light, YawPredictor(), AnalyticPlanner(), [11], k=3, perturbation=CANDIDATES, record=True,
                      skip_reasons=["missed"])  # fmt: skip
    assert len(r.samples) == 3 and r.skip_reasons == ("missed",)
    for j, s in enumerate(r.samples):
        assert keys.LABEL in s and s[keys.LABEL].tolist() == r.label[:, j].astype(np.uint8).tolist()
        np.testing.assert_allclose(s[keys.GRASP][:, :4], r.candidates[:, j, :4], atol=1e-6)
    np.testing.assert_array_equal(r.selectable, [[x != "missed" for x in r.reject_reason[0]]])


@pytest.mark.sim
def test_state_restore_replays_the_same_capture(light):
    cmd = reset_episode(light, [12])
    first = plan_grasp(light, AnalyticPlanner())
    snap = light.unwrapped.save_episode_state()
    cand = candidate_grasps(first, 2, CANDIDATES, [12])[1]
    samples, base = [], light.unwrapped
    for _ in range(2):
        light.unwrapped.restore_episode_state(snap)
        obj = base.obj.pose.raw_pose.clone()
        assert torch.isnan(base._lift_start).all()  # the previous lift's mark is undone
        ex = execute_grasp(light, cand, commander=cmd)
        samples.append(episode_sample(light, [12], ex, torch.zeros(1, dtype=torch.bool)))
        lift_and_label(light, ex)  # move everything far from the saved state before restoring again
    torch.testing.assert_close(obj, snap.state["actors"][base.obj.name][:, :7])
    for k in (keys.PAD_FORCE, keys.GRIPPER_WIDTH, keys.OBJECT_POSE, keys.TACTILE_LEFT_RGB, keys.SIDE_DEPTH):
        np.testing.assert_array_equal(samples[0][k], samples[1][k], err_msg=k)


@pytest.mark.sim
def test_run_grasp_episode_is_the_composition_of_its_phases(make_task_env):
    # each path in a fresh env: a seeded reset does not undo PhysX's history of the earlier attempts in an env
    # (docs/collect.md, bit-identical resume), so two attempts in one env need not agree to the last bit
    pert = GraspPerturbation(seed=3)
    envs = [make_task_env(LIGHT_BOX, side_camera_size=64) for _ in range(2)]
    try:
        r = run_grasp_episode(envs[0], [13], AnalyticPlanner(), pert)
        cmd = reset_episode(envs[1], [13])
        ex = execute_grasp(envs[1], plan_grasp(envs[1], AnalyticPlanner(), pert, [13]), commander=cmd)
        label = lift_and_label(envs[1], ex)
        s = episode_sample(envs[1], [13], ex, label)
    finally:
        for e in envs:
            e.close()
    assert reject_reasons(ex) == r.reject_reason and label.tolist() == r.label.tolist()
    assert set(s) == set(r.sample)
    for k, v in r.sample.items():
        np.testing.assert_array_equal(s[k], v, err_msg=k)


@pytest.mark.sim
@pytest.mark.slow
def test_evaluate_selection_reports_both_splits(make_task_env):
    out = evaluate_selection(
        lambda oid: make_task_env(oid, side_camera_size=64),
        YawPredictor(),
        {"known": [LIGHT_BOX], "unknown": ["box:50x30x50@0.1"]},
        SelectionConfig(episodes=2, k=2, candidate_noise=dataclasses.asdict(CANDIDATES), progress=False),
    )
    assert out["k"] == 2 and set(out["splits"]) == {"known", "unknown"}
    for split in out["splits"].values():
        assert split["episodes"] == 2
        (obj,) = split["per_object"].values()
        assert obj["planner_success"] == split["planner_success"]
        for key in ("planner_success", "predictor_success", "filter_success", "oracle_success"):
            assert split[key] in (0.0, 0.5, 1.0)
        assert split["oracle_success"] >= max(split["planner_success"], split["predictor_success"])
        assert len(obj["episodes_detail"]) == 2 and len(obj["episodes_detail"][0]["label"]) == 2


@pytest.mark.sim
def test_replay_of_an_ensemble_run_is_the_run_of_one_member_with_fewer_candidates(make_task_env):
    from lightning_module.predictor import EnsemblePredictor

    def run(predictor, k):
        cfg = SelectionConfig(episodes=1, k=k, candidate_noise=dataclasses.asdict(CANDIDATES), progress=False, seed=4)
        return evaluate_selection(lambda oid: make_task_env(oid, side_camera_size=64), predictor, [LIGHT_BOX], cfg)

    ens = run(EnsemblePredictor([YawPredictor(), NegYawPredictor()]), 4)
    (ep,) = ens["splits"]["known"]["per_object"][LIGHT_BOX]["episodes_detail"]
    assert np.array(ep["member_probability"]).shape == (2, 4)
    np.testing.assert_allclose(np.mean(ep["member_probability"], 0), ep["probability"], atol=2e-4)
    live = run(NegYawPredictor(), 2)  # what member 1 alone would have done with the first two candidates
    (ep2,) = live["splits"]["known"]["per_object"][LIGHT_BOX]["episodes_detail"]
    assert ep2["label"] == ep["label"][:2] and ep2["reason"] == ep["reason"][:2]  # the same grasps, the same lifts
    assert ep2["probability"] == ep["member_probability"][1][:2]
    again = replay(ens, k=2, member=1)
    (ep3,) = again["splits"]["known"]["per_object"][LIGHT_BOX]["episodes_detail"]
    assert ep3["chosen"] == ep2["chosen"]
    for key in ("planner_success", "predictor_success", "filter_success", "oracle_success", "chose_first_share"):
        assert again["splits"]["known"][key] == live["splits"]["known"][key], key


def test_pool_joins_the_episodes_of_one_rule():
    a = _ensemble_result()
    b = _ensemble_result()
    for e, seed in zip(b["splits"]["known"]["per_object"]["obj"]["episodes_detail"], (3, 4), strict=True):
        e["seed"] = seed
        e["label"] = [1] * 3  # every candidate holds in b's episodes
    both = pool([a, b])
    known = both["splits"]["known"]
    assert known["episodes"] == 4 and len(known["per_object"]["obj"]["episodes_detail"]) == 4
    # a: planner 0.5, pick 0.0 (see the replay test); b: everything holds
    assert (known["planner_success"], known["predictor_success"], known["oracle_success"]) == (0.75, 0.5, 1.0)
    assert both["pooled"] == 2
    with pytest.raises(ValueError, match="repeats episode seeds"):
        pool([a, a])
    with pytest.raises(ValueError, match=r"differs from result 0 in \['margin'\]"):
        pool([a, {**b, "margin": 0.1}])
    with pytest.raises(ValueError, match="no results"):
        pool([])


def test_the_planner_is_chosen_by_name_or_target_and_checked_up_front():
    from maniskill_tactile.grasp.grconvnet import GRConvNetPlanner

    assert isinstance(SelectionConfig().make_planner(), AnalyticPlanner)
    assert isinstance(SelectionConfig(planner="grconvnet").make_planner(), GRConvNetPlanner)
    target = {"_target_": "maniskill_tactile.grasp.planner.AnalyticPlanner"}
    assert isinstance(SelectionConfig(planner=target).make_planner(), AnalyticPlanner)
    with pytest.raises(ValueError, match=r"no planner config 'nope'.*grconvnet"):
        SelectionConfig(planner="nope")
    with pytest.raises(ValueError, match="candidates must be one of"):
        SelectionConfig(candidates="random")


@pytest.mark.sim
def test_detector_candidates_are_the_planners_distinct_peaks(light):
    from maniskill_tactile.grasp.grconvnet import GRConvNetPlanner
    from maniskill_tactile.grasp_selection.online import detector_candidates

    planner = GRConvNetPlanner()
    reset_episode(light, [11])
    first = plan_grasp(light, planner)
    cands = detector_candidates(light, planner, first, 4)
    assert len(cands) == 4 and cands[0] is first
    xy = torch.stack([c.as_array()[0, :2] for c in cands])
    # greedy peak picking: the first choice is the best peak, the others lie >= min_distance (2 cm) from every
    # earlier one unless the detector ran out of peaks (then quality 0 marks the repeats)
    for j in range(1, 4):
        if float(cands[j].as_array()[0, 5]) > 0:
            assert float(torch.cdist(xy[j : j + 1], xy[:j]).min()) >= 0.02 - 1e-6
    # candidate j does not depend on k (what replay assumes)
    again = detector_candidates(light, planner, first, 2)
    torch.testing.assert_close(again[1].as_array(), cands[1].as_array())
    with pytest.raises(ValueError, match="top_k"):
        detector_candidates(light, AnalyticPlanner(), first, 2)


def test_object_bootstrap_resamples_whole_objects():
    from maniskill_tactile.grasp_selection.results import object_bootstrap, object_gain_interval

    # two objects of 50 episodes: the gain is +1 on one and 0 on the other -> mean 0.5; resampling objects gives
    # all-one or all-zero draws a quarter of the time each, so the interval spans [0, 1]; per-episode it would not
    mean, lo, hi = object_bootstrap({"a": [1.0] * 50, "b": [0.0] * 50})
    assert mean == 0.5 and lo == 0.0 and hi == 1.0
    assert object_bootstrap({"a": [0.2, 0.4]}) == (pytest.approx(0.3), pytest.approx(0.3), pytest.approx(0.3))
    # restore-based episodes: arms from every candidate's label
    eps = [{"label": [0, 1, 1], "valid": [True, True, True], "chosen": 1},
           {"label": [1, 0, 0], "valid": [False, True, True], "chosen": 2}]
    result = {"splits": {"known": {"per_object": {"o": {"episodes_detail": eps}}}}}
    (g,) = object_gain_interval(result, "predictor", "first_choice").values()
    assert g[0] == 0.0  # +1 then -1
    # first valid: candidate 0 (fails) in the first episode, candidate 1 (fails) in the second; oracle holds both
    (g,) = object_gain_interval(result, "oracle", "first_valid").values()
    assert g[0] == 1.0
    (g,) = object_gain_interval(result, "predictor", "first_valid").values()
    assert g[0] == 0.5  # +1 (candidate 1 holds), then 0 (candidate 2 fails like candidate 1)


def test_sensed_disturbance_follows_the_visible_object():
    from maniskill_tactile.grasp.episode import EpisodeConfig, sensed_disturbance

    h = w = 20
    yy, xx = torch.meshgrid(torch.arange(h) * 0.005, torch.arange(w) * 0.005, indexing="ij")

    def view(dx=0.0, top=0.05):  # a 5 x 5-pixel (25 mm) block of height `top` shifted by dx metres
        z = torch.where((xx - dx >= 0.03) & (xx - dx < 0.055) & (yy >= 0.03) & (yy < 0.055), top, 0.0)
        pts = torch.stack([xx, yy, z], -1)[None]
        return pts, pts[..., 2] > 0.004

    cfg = EpisodeConfig(disturb_shift=0.01, disturb_com_dz=0.003)
    assert sensed_disturbance(view(), view(0.005), cfg).tolist() == [False]  # 5 mm < 1 cm
    assert sensed_disturbance(view(), view(0.015), cfg).tolist() == [True]
    assert sensed_disturbance(view(), view(top=0.045), cfg).tolist() == [True]  # tipped: top 5 mm lower
    gone = (view()[0], torch.zeros(1, h, w, dtype=torch.bool))
    assert sensed_disturbance(view(), gone, cfg).tolist() == [True]


@pytest.mark.sim
def test_deployable_episode_probes_in_one_scene_and_lifts_only_the_chosen(light):
    from maniskill_tactile.grasp_selection.deployable import ARMS, deployed_episode

    cfg = SelectionConfig(k=3, candidate_noise=dataclasses.asdict(CANDIDATES), progress=False)
    r = deployed_episode(light, YawPredictor(), AnalyticPlanner(), [11], cfg)
    assert r["probability"].shape == (1, 3) and len(r["reason"][0]) == 3
    assert "disturbed" not in r["reason"][0]  # the touch rule at the capture; disturbance is sensed afterwards
    valid = np.array([x == "" for x in r["reason"][0]])
    assert valid.any(), r["reason"]
    yaw = np.where(valid, r["probability"][0], -np.inf)
    assert int(r["chosen"][0]) == int(np.argmax(yaw)) or (valid[0] and yaw.max() - yaw[0] <= cfg.margin)
    assert int(r["first_valid"][0]) == int(np.argmax(valid))
    assert set(r["labels"]) == set(ARMS)
    # a light box, centred grasps: every arm holds, and the camera saw no probe move it beyond the thresholds
    # wherever the simulator says it did not
    assert all(bool(r["labels"][a][0]) for a in ARMS), r["labels"]
    agree = r["sensed_disturbed"] == r["true_disturbed"]
    assert agree.mean() >= 2 / 3, (r["sensed_disturbed"], r["true_disturbed"])


def test_gentle_choice_is_the_lowest_force_predicted_to_hold():
    from maniskill_tactile.grasp_selection.rule import choose_gentle

    prob = np.array([[0.9, 0.85, 0.95, 0.5], [0.3, 0.4, 0.2, 0.1], [0.9, 0.9, 0.9, 0.9]])
    force = np.array([[8.0, 2.0, 2.0, 1.0], [1.0, 2.0, 4.0, 8.0], [4.0, 2.0, 2.0, 8.0]])
    valid = np.array([[True, True, True, True], [True, True, True, True], [True, False, True, True]])
    # row 0: >= 0.8 at 8, 2, 2 N -> 2 N, the likelier of the two (index 2); 1 N misses tau
    # row 1: nothing reaches tau -> the most likely (index 1); row 2: index 1 is not selectable -> 2 N at index 2
    assert choose_gentle(prob, valid, force, 0.8).tolist() == [2, 1, 2]
    assert choose_gentle(prob, valid, force, 0.0).tolist() == [3, 0, 2]  # everything qualifies: lowest force


def test_first_sure_choice_stops_at_the_first_trusted_probe():
    from maniskill_tactile.grasp_selection.rule import choose_first_sure

    prob = np.array([[0.5, 0.95, 0.99], [0.3, 0.4, 0.2], [0.9, 0.95, 0.2]])
    valid = np.array([[True, True, True], [True, True, False], [False, True, True]])
    # row 0: index 1 is the first >= 0.9 (not the likelier 2); row 1: none -> the most likely selectable (1),
    # not sure; row 2: index 0 is not selectable -> 1
    chosen, sure = choose_first_sure(prob, valid, 0.9)
    assert chosen.tolist() == [1, 1, 1] and sure.tolist() == [True, False, True]


def test_first_valid_gentle_stops_at_the_first_valid_grasp_and_only_lowers_its_force():
    from maniskill_tactile.grasp_selection.rule import choose_first_valid_gentle

    # 2 grasps x 3 levels (grasp-major). row 0: grasp 0 valid, level 1 is the first trusted -> 1 (not grasp 1's
    # likelier 0.99); row 1: grasp 0 valid but never trusted -> its strongest level (2), held, not grasp 1's
    # trusted 3; row 2: grasp 0 rejected -> grasp 1, trusted at its first level (3); row 3: nothing valid ->
    # first_sure's fallback (the most likely by raw P, index 5), not held
    prob = np.array([[0.5, 0.92, 0.95, 0.99, 0.99, 0.99],
                     [0.5, 0.6, 0.7, 0.95, 0.99, 0.99],
                     [0.99, 0.99, 0.99, 0.91, 0.95, 0.99],
                     [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]])  # fmt: skip
    valid = np.array([[True] * 6, [True] * 6, [False] * 3 + [True] * 3, [False] * 6])
    chosen, held = choose_first_valid_gentle(prob, valid, 0.9, 3)
    assert chosen.tolist() == [1, 2, 3, 5] and held.tolist() == [True, True, True, False]
    with pytest.raises(ValueError, match="not grasps x 4 levels"):
        choose_first_valid_gentle(prob, valid, 0.9, 4)


def test_first_valid_capture_follows_the_validity_rule_not_skip_reasons():
    from maniskill_tactile.grasp_selection.rule import first_valid_capture

    # 2 grasps x 2 levels: row 0's grasp 0 is one_finger -> grasp 1 at its last level (3); row 1: grasp 0 kept ->
    # 1; row 2: nothing kept -> grasp 0's last level (1). A predictor allowed one_finger candidates
    # (skip_reasons=[]) does not move this arm: it takes no skip_reasons at all
    reasons = [["one_finger", "one_finger", "", ""], ["", "", "", ""], ["missed"] * 4]
    assert first_valid_capture(reasons, 2).tolist() == [3, 1, 1]
    assert first_valid_capture(reasons, 1).tolist() == [2, 0, 0]


def test_first_valid_gentle_needs_force_levels_and_the_deployable_protocol():
    from maniskill_tactile.grasp_selection.config import SelectionConfig

    with pytest.raises(ValueError, match="needs hold_forces"):
        SelectionConfig(objective="first_valid_gentle", protocol="deployable")
    with pytest.raises(ValueError, match="protocol='deployable'"):
        SelectionConfig(objective="first_valid_gentle", hold_forces=[1.0, 8.0])
    SelectionConfig(objective="first_valid_gentle", hold_forces=[1.0, 8.0], protocol="deployable")
    for bad in ({"protocol": "deployable"}, {"hold_forces": [1.0, 8.0]}):  # straight closes need both
        with pytest.raises(ValueError, match="direct_levels"):
            SelectionConfig(force_rule={"direct_levels": True}, **bad)


def test_gentle_summary_compares_with_the_strongest_fixed_force():
    from maniskill_tactile.grasp_selection.results import gentle_summary, replayable

    # two grasps x levels (2, 8) N; the strongest fixed force = candidate 1 (grasp 0 at 8 N)
    eps = [{"probability": [0.9, 0.95, 0.2, 0.3], "label": [1, 1, 0, 1], "valid": [True] * 4, "chosen": 0,
            "hold_force": [2.0, 8.0, 2.0, 8.0]},
           {"probability": [0.1, 0.6, 0.9, 0.9], "label": [0, 1, 1, 1], "valid": [True] * 4, "chosen": 2,
            "hold_force": [2.0, 8.0, 2.0, 8.0]}]  # fmt: skip
    result = {"hold_forces": [2.0, 8.0], "objective": "gentle", "tau": 0.8,
              "splits": {"known": {"per_object": {"o": {"episodes_detail": eps}}}}}  # fmt: skip
    g = gentle_summary(result)["known"]
    assert (g["chosen_success"], g["chosen_force"]) == (1.0, 2.0)
    assert (g["strongest_success"], g["strongest_force"]) == (1.0, 8.0) and g["force_saving"] == 0.75
    assert (g["likely_success"], g["likely_force"]) == (1.0, 5.0)  # candidates 1 (8 N) and 2 (2 N)
    assert not replayable(result)
    with pytest.raises(ValueError, match="not replayed"):
        replay(result)
    with pytest.raises(ValueError, match="needs hold_forces"):
        SelectionConfig(objective="gentle")


@pytest.mark.sim
def test_hold_force_levels_expand_every_grasp(light):
    r = select_grasps(light, YawPredictor(), AnalyticPlanner(), [11], k=2, perturbation=CANDIDATES,
                      hold_forces=[1.0, 8.0], objective="gentle", tau=0.0)  # fmt: skip
    assert r.candidates.shape == (1, 4, 6) and r.hold_force.tolist() == [[1.0, 8.0, 1.0, 8.0]]
    np.testing.assert_allclose(r.candidates[0, 0], r.candidates[0, 1])  # the same grasp at both levels
    selectable = np.array([x == "" for x in r.reject_reason[0]])
    assert selectable.any(), r.reject_reason
    assert r.hold_force[0, r.chosen[0]] == r.hold_force[0][selectable].min()  # tau 0: the gentlest selectable


@pytest.mark.sim
def test_deployable_force_levels_squeeze_each_grasp_and_lift_the_gentlest(light):
    from maniskill_tactile.grasp_selection.deployable import FORCE_ARMS, deployed_episode

    # levels given unsorted: the squeeze test climbs them in order, so candidates are (grasp 0 at 1, 4 N, grasp 1 ...)
    cfg = SelectionConfig(k=2, candidate_noise=dataclasses.asdict(CANDIDATES), hold_forces=[4.0, 1.0],
                          objective="gentle", tau=0.0, episode={"hold_force_dist": {"low": 2.5}}, progress=False,
                          protocol="deployable", force_rule=ForceRuleConfig(direct_levels=True))
    r = deployed_episode(light, YawPredictor(), AnalyticPlanner(), [11], cfg)
    # grasp 0 also closed straight at each level: the top one is the strongest fixed arm's close
    assert r["first_grasp_direct_labels"].shape == (1, 2) and r["first_grasp_direct_labels"].all()
    assert r["first_grasp_direct_labels"][:, -1].tolist() == r["labels"]["strongest_fixed"].tolist()
    # what the pads read after each straight close (the centred box: both near the level), and each lower close
    # squeezed on to the strongest level and lifted (the top level's is the straight close itself)
    assert r["first_grasp_direct_pad_forces"].shape == (1, 2, 2)
    np.testing.assert_allclose(r["first_grasp_direct_pad_forces"][0], [[1.0, 1.0], [4.0, 4.0]], rtol=0.25)
    assert r["first_grasp_direct_squeezed_labels"].shape == (1, 2) and r["first_grasp_direct_squeezed_labels"].all()
    assert r["probability"].shape == (1, 4) and r["hold_force"].tolist() == [[1.0, 4.0, 1.0, 4.0]]
    # each capture at its level: the weaker pad near the commanded force (the centred box carries it on both)
    np.testing.assert_allclose(r["mean_pad_force"][0], [1.0, 4.0, 1.0, 4.0], rtol=0.25)
    valid = np.array([x == "" for x in r["reason"][0]])
    assert valid.reshape(2, 2).all(1).any(), r["reason"]  # levels of one grasp share the close's verdict
    assert r["hold_force"][0, r["chosen"][0]] == 1.0  # tau 0: the gentlest selectable candidate
    g = int(np.argmax(valid.reshape(2, 2).any(1)))
    assert int(r["first_valid"][0]) == 2 * g + 1  # the first valid grasp, where its squeeze test ends (4 N)
    assert set(r["labels"]) == set(r["arm_force"]) == set(FORCE_ARMS)
    assert r["arm_force"]["first_choice"].tolist() == [2.5] and r["arm_force"]["strongest_fixed"].tolist() == [4.0]
    assert r["arm_force"]["predictor"].tolist() == [1.0] and r["arm_force"]["first_valid"].tolist() == [4.0]
    assert r["arm_force"]["squeezed_strongest"].tolist() == [4.0]  # grasp 0 where its squeeze test ends
    # grasp 0 lifted from each capture of its squeeze test: the last one is the squeezed-strongest arm
    assert r["first_grasp_level_labels"].shape == (1, 2) and r["first_grasp_level_labels"].all()
    assert r["labels"]["squeezed_strongest"].tolist() == r["first_grasp_level_labels"][:, -1].tolist()
    assert r["factor_probability"] is None
    lever = r["grasp_lever"].reshape(2, 2)  # per capture: the levels of one grasp share it
    assert np.isfinite(lever).all() and (lever[:, 0] == lever[:, 1]).all() and (lever < 0.03).all()
    assert all(bool(r["labels"][a][0]) for a in FORCE_ARMS), r["labels"]  # 0.1 kg holds at 1 N (test_episode)
    # the sequential robot: with tau 0 it stops at the first valid probe (that grasp at 1 N) and lifts it as held
    # (asked through a product of two predictors: each factor's probabilities are stored, their product chooses)
    from lightning_module.predictor import ProductPredictor

    seq = deployed_episode(light, ProductPredictor([YawPredictor(), YawPredictor()]), AnalyticPlanner(), [11],
                           dataclasses.replace(cfg, objective="first_sure", force_rule=ForceRuleConfig()))
    assert seq["first_grasp_direct_labels"] is None and seq["first_grasp_direct_squeezed_labels"] is None
    f = seq["factor_probability"]
    assert f.shape == (1, 2, 4) and np.allclose(f[:, 0], f[:, 1]) and np.allclose(seq["probability"], f.prod(1))
    assert int(seq["chosen"][0]) == 2 * g and seq["lifted_as_held"].tolist() == [True]
    assert seq["arm_force"]["predictor"].tolist() == [1.0] and bool(seq["labels"]["predictor"][0])


@pytest.mark.sim
def test_evaluate_deployable_reports_each_split_and_object(make_task_env):
    from maniskill_tactile.grasp_selection.deployable import ARMS, evaluate_deployable

    cfg = SelectionConfig(episodes=1, k=2, candidate_noise=dataclasses.asdict(CANDIDATES), progress=False)
    out = evaluate_deployable(lambda oid: make_task_env(oid, side_camera_size=64), YawPredictor(),
                              {"known": [LIGHT_BOX], "unknown": ["box:50x30x50@0.1"]}, cfg, AnalyticPlanner())  # fmt: skip
    assert out["protocol"] == "deployable" and set(out["splits"]) == {"known", "unknown"}
    for split in out["splits"].values():
        (obj,) = split["per_object"].values()
        assert split["episodes"] == obj["episodes"] == 1 and len(obj["episodes_detail"]) == 1
        assert all(split[f"{arm}_success"] == obj[f"{arm}_success"] for arm in ARMS)


def test_arms_of_names_the_squeezed_arm_only_where_a_result_has_it():
    from maniskill_tactile.grasp_selection.deployable import ARMS, FORCE_ARMS, arms_of

    assert arms_of({"hold_forces": None, "splits": {}}) == ARMS
    new = {"hold_forces": [1.0, 8.0], "splits": {"known": {"squeezed_strongest_success": 0.9}}}
    assert arms_of(new) == FORCE_ARMS
    old = {"hold_forces": [1.0, 8.0], "splits": {"known": {"strongest_fixed_success": 0.9}}}  # written before the arm
    assert "squeezed_strongest" not in arms_of(old) and "strongest_fixed" in arms_of(old)
    assert arms_of({"strongest_fixed_label": 1, "squeezed_strongest_label": 0}) == FORCE_ARMS
    assert arms_of({"strongest_fixed_label": 1}) == tuple(a for a in FORCE_ARMS if a != "squeezed_strongest")


def test_lift_captures_lifts_a_capture_several_arms_share_once(monkeypatch):
    from types import SimpleNamespace

    import torch

    from maniskill_tactile.grasp_selection import deployable as dep

    restored = []
    env = SimpleNamespace(unwrapped=SimpleNamespace(restore_episode_state=restored.append))
    ex = SimpleNamespace(hold_w=torch.zeros(2), unstable=torch.zeros(2, dtype=torch.bool))
    monkeypatch.setattr(dep.dataclasses, "replace", lambda e, **kw: e)
    # lifted from capture j, sub-scene 0 holds when j is even and sub-scene 1 always
    monkeypatch.setattr(dep, "lift_and_label", lambda env, e, cfg: torch.tensor([restored[-1] % 2 == 0, True]))
    captures = [(j, ex) for j in range(3)]
    lifted: dict = {}
    first = dep._lift_captures(env, captures, np.array([0, 1]), None, lifted)
    again = dep._lift_captures(env, captures, np.array([1, -1]), None, lifted)
    assert restored == [0, 1]  # capture 1 lifted once for both calls
    assert first.tolist() == [True, True] and again.tolist() == [False, False]
    assert dep._lift_captures(env, captures, np.array([1, 1]), None).tolist() == [False, True]  # no cache: lifted
    assert restored == [0, 1, 1]
