"""Grasp selection scored on the lift or the pose-stable label (`SelectionConfig.label`), in both protocols.

The simulator's phases are replaced by fakes whose candidate j lifts with LIFT[j] and stays pose-stable with
STABLE[j], so each arm's outcome is known: with label=lift every arm reads LIFT, with label=stable STABLE.
"""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from maniskill_tactile import keys
from maniskill_tactile.grasp_selection import deployable, online
from maniskill_tactile.grasp_selection.config import SelectionConfig, from_overrides
from maniskill_tactile.grasp_selection.results import pool, rule_of

LIFT = [True, True, False, True]  # candidate j's lift label
STABLE = [False, True, True, False]  # and its pose-stable label (both differ from LIFT's arms below)
PROB = [0.2, 0.1, 0.9, 0.3]  # the predictor picks candidate 2


@dataclasses.dataclass
class FakeExecution:
    j: int  # which candidate was executed
    hold_w: torch.Tensor
    unstable: torch.Tensor
    disturbed: torch.Tensor
    hold_force: torch.Tensor
    label_stable: torch.Tensor | None = None
    hold_rotation: torch.Tensor | None = None
    hold_slip: torch.Tensor | None = None


class IndexPredictor:
    """P(success) of candidate j is PROB[j] (the fake sample's grasp carries j)."""

    modalities: list[str] = []

    def predict(self, batch):
        return np.array([PROB[int(batch[keys.GRASP][0, 0])]])


@pytest.fixture
def fake_sim(monkeypatch):
    """One sub-scene; candidate j is a grasp whose as_array() starts with j; lifting candidate j gives LIFT[j]
    and leaves STABLE[j] in the execution, as `lift_and_label` does."""
    lifts = []
    env = SimpleNamespace(unwrapped=SimpleNamespace(save_episode_state=lambda: None,
                                                    restore_episode_state=lambda s: None, sub_object_ids=["obj"]))
    cands = [SimpleNamespace(j=j, as_array=lambda j=j: torch.tensor([[float(j), 0, 0, 0, 0, 0]]))
             for j in range(len(LIFT))]

    def execute(env, cand, cfg, cmd, *a, **kw):
        z = torch.zeros(1)
        return FakeExecution(cand.j, z, z.bool(), z.bool(), torch.ones(1))

    def lift(env, ex, cfg=None):
        lifts.append(ex.j)
        ex.label_stable, ex.hold_rotation, ex.hold_slip = torch.tensor([STABLE[ex.j]]), torch.ones(1), torch.ones(1)
        return torch.tensor([LIFT[ex.j]])

    def sample(env, seeds, ex, label):
        return {keys.GRASP: np.array([[float(ex.j), 0, 0, 0, 0, 0]]), keys.LABEL: np.zeros(1, np.uint8),
                keys.PAD_FORCE: np.ones((1, 2)), keys.GRASP_LEVER: np.zeros(1)}

    for mod in (online, deployable):
        monkeypatch.setattr(mod, "reset_episode", lambda env, seeds: None)
        monkeypatch.setattr(mod, "plan_grasp", lambda *a, **kw: cands[0])
        monkeypatch.setattr(mod, "candidate_grasps", lambda first, k, p, seeds: cands[:k])
        monkeypatch.setattr(mod, "execute_grasp", execute)
        monkeypatch.setattr(mod, "lift_and_label", lift)
        monkeypatch.setattr(mod, "episode_sample", sample)
        monkeypatch.setattr(mod, "reject_reasons", lambda ex, cfg=None: [""])
    monkeypatch.setattr(deployable, "overhead_object_points", lambda env: None)
    monkeypatch.setattr(deployable, "release_and_retreat", lambda env, ex, cfg=None: None)
    monkeypatch.setattr(deployable, "sensed_disturbance", lambda a, b, cfg=None: torch.zeros(1, dtype=torch.bool))
    return env, lifts


def test_the_label_is_lift_or_stable_and_a_bad_one_is_refused():
    assert SelectionConfig().label == "lift" and from_overrides(["label=stable"]).label == "stable"
    with pytest.raises(ValueError, match=r"SelectionConfig.label must be one of \['lift', 'stable'\].*'pose'"):
        SelectionConfig(label="pose")
    with pytest.raises(ValueError, match="label must be one of"):
        online.read_outcome(torch.tensor([True]), None, "held")


@pytest.mark.parametrize("label, truth", [("lift", LIFT), ("stable", STABLE)])
def test_restore_arms_and_oracle_read_the_chosen_label(fake_sim, label, truth):
    env, _ = fake_sim
    r = online.select_grasps(env, IndexPredictor(), None, [3], k=4, label=label, record=True)
    assert r.label[0].tolist() == truth and int(r.chosen[0]) == 2
    assert r.planner_label[0] == truth[0] and r.predictor_label[0] == truth[2]
    assert r.filter_label[0] == truth[0] and r.oracle_label[0] == any(truth)
    assert r.random_success[0] == np.mean(truth)
    # a recorded row keeps the lift label as keys.LABEL whatever the run scores, and the pose-stable columns
    assert [int(s[keys.LABEL][0]) for s in r.samples] == LIFT
    assert [int(s[keys.LABEL_STABLE][0]) for s in r.samples] == STABLE


@pytest.mark.parametrize("label, truth", [("lift", LIFT), ("stable", STABLE)])
def test_deployable_arms_read_the_chosen_label(fake_sim, label, truth):
    env, lifts = fake_sim
    cfg = SelectionConfig(protocol="deployable", k=4, label=label)
    out = deployable.deployed_episode(env, IndexPredictor(), None, [3], cfg)
    assert int(out["chosen"][0]) == 2 and int(out["first_valid"][0]) == 0
    assert {a: bool(v[0]) for a, v in out["labels"].items()} == {
        "first_choice": truth[0], "first_valid": truth[0], "predictor": truth[2]}
    assert lifts == [0, 0, 2]  # first choice, first valid (from its capture), the predictor's grasp again


def test_the_result_names_its_label_and_runs_of_two_labels_do_not_pool(fake_sim):
    from lightning_module.select_grasps import deployable_summary, summary

    env, _ = fake_sim
    env.unwrapped.num_envs = 1
    runs = {}
    for label in ("lift", "stable"):
        cfg = SelectionConfig(k=4, episodes=2, label=label, progress=False)
        runs[label] = online.evaluate_selection(lambda oid: SimpleNamespace(**vars(env), close=lambda: None),
                                                IndexPredictor(), ["obj"], cfg, planner=object())
    lift, stable = runs["lift"], runs["stable"]
    assert lift["label"] == "lift" and stable["label"] == "stable"
    assert lift["splits"]["known"]["oracle_success"] == 1.0 and lift["splits"]["known"]["predictor_success"] == 0.0
    assert stable["splits"]["known"]["planner_success"] == 0.0 and stable["splits"]["known"]["predictor_success"] == 1.0
    assert rule_of({k: v for k, v in lift.items() if k != "label"}) == rule_of(lift)  # older results: lift
    with pytest.raises(ValueError, match="differs from result 0 in \\['label'\\]"):
        pool([lift, {**stable, "seed": 1}])
    assert "pose-stable label" in summary(stable) and "lift label" in summary(lift)
    dep = {"k": 4, "margin": 0.0, "label": "stable", "splits": {}}
    assert "success = the pose-stable label" in deployable_summary(dep)
