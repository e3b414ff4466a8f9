"""GraspStabilityPredictor: checkpoint round trip, live-observation adapter, clear errors on wrong inputs."""

from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest
import torch
from hydra import compose, initialize_config_dir

from lightning_module.fake_data import make_fake_dataset
from lightning_module.module import GraspStabilityModule
from lightning_module.predictor import GraspStabilityPredictor
from lightning_module.train import train
from maniskill_tactile import keys

CONF = Path(__file__).resolve().parents[1] / "conf"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = make_fake_dataset(tmp_path_factory.mktemp("ds"), n_samples=40, n_unknown=0, side_size=(32, 32),
                             tactile_size=(40, 30), rows_per_shard=20)
    out = tmp_path_factory.mktemp("run")
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("train", overrides=[
            f"data.root={root}", f"output_dir={out}", "modality=vision_depth", "image_size=32",
            "data.batch_size=6", "data.num_workers=0", "data.norm_samples=8", "trainer.fast_dev_run=true",
            "trainer.accelerator=cpu", "trainer.enable_progress_bar=false"])
    m = train(cfg)
    return root, Path(m["checkpoint"]), pd.read_csv(out / "predictions.csv")


def _rows(root, sample_ids):
    """The dataset-key arrays (HWC uint8 / HW metres) of ``sample_ids``, read straight from the shards."""
    index = pd.read_csv(root / "index.csv").set_index("sample_id").loc[sample_ids]
    out = {keys.SIDE_RGB: [], keys.SIDE_DEPTH: []}
    for r in index.itertuples():
        with h5py.File(root / r.shard, "r") as f:
            for k in out:
                out[k].append(f[k][r.row])
    return {k: np.stack(v) for k, v in out.items()}


def test_checkpoint_round_trip_identical_predictions(run):
    root, ckpt, pred = run
    p = GraspStabilityPredictor.from_checkpoint(ckpt, device="cpu")
    assert p.modalities == ["depth", "vision"] and p.image_size == 32 and p.touch_source == "rgb"
    batch = _rows(root, pred["sample_id"].tolist())
    probs = p.predict(batch)
    assert probs.shape == (len(pred),) and probs.dtype == np.float32
    np.testing.assert_allclose(probs, pred["prob"].to_numpy(), atol=1e-5)  # the in-memory model's output
    np.testing.assert_array_equal(GraspStabilityPredictor.from_checkpoint(ckpt, "cpu").predict(batch), probs)
    one = p.predict({k: v[0] for k, v in batch.items()})  # a single unbatched sample
    np.testing.assert_allclose(one, probs[:1], atol=1e-5)


def test_live_observation_adapter(run):
    root, ckpt, pred = run
    p = GraspStabilityPredictor.from_checkpoint(ckpt, device="cpu")
    batch = _rows(root, pred["sample_id"].tolist()[:3])
    obs = {"sensor_data": {keys.SIDE_CAMERA: {keys.RGB: torch.from_numpy(batch[keys.SIDE_RGB]),
                                               keys.DEPTH: torch.from_numpy(batch[keys.SIDE_DEPTH])[..., None]}},
           "extra": {}}
    np.testing.assert_allclose(p.predict(obs), p.predict(batch), atol=1e-6)


def test_missing_or_wrong_modality_raises(run):
    root, ckpt, pred = run
    p = GraspStabilityPredictor.from_checkpoint(ckpt, device="cpu")
    batch = _rows(root, pred["sample_id"].tolist()[:2])
    with pytest.raises(KeyError, match="side_depth"):
        p.predict({keys.SIDE_RGB: batch[keys.SIDE_RGB]})
    with pytest.raises(KeyError, match="side_rgb"):
        p.predict({keys.TACTILE_LEFT_RGB: np.zeros((2, 40, 30, 3), np.uint8), keys.SIDE_DEPTH: batch[keys.SIDE_DEPTH]})
    with pytest.raises(ValueError, match="uint8"):
        p.predict({**batch, keys.SIDE_RGB: batch[keys.SIDE_RGB].astype(np.float32)})
    with pytest.raises(ValueError, match="batch size"):
        p.predict({**batch, keys.SIDE_DEPTH: batch[keys.SIDE_DEPTH][:1]})
    with pytest.raises(FileNotFoundError):
        GraspStabilityPredictor.from_checkpoint(ckpt.parent / "nope.ckpt")


def _observation(batch: dict, pad_forces) -> dict:
    """An env observation (obs_mode="sensor_data") holding the dataset rows ``batch`` and these pad forces."""
    sensors = {keys.SIDE_CAMERA: {keys.RGB: torch.from_numpy(batch[keys.SIDE_RGB]),
                                  keys.DEPTH: torch.from_numpy(batch[keys.SIDE_DEPTH])}}
    return {"agent": {}, "extra": {keys.PAD_FORCES: torch.tensor(pad_forces, dtype=torch.float32)},
            "sensor_data": sensors}


def test_an_observation_must_be_a_grasp_time_sensor_data_one(run):
    root, ckpt, pred = run
    p = GraspStabilityPredictor.from_checkpoint(ckpt, device="cpu")
    batch = _rows(root, pred["sample_id"].tolist()[:2])
    held = _observation(batch, [[3.1, 2.7], [2.2, 5.0]])
    np.testing.assert_allclose(p.predict(held), p.predict(batch), atol=1e-6)
    # obs_mode="state": one flat tensor
    with pytest.raises(TypeError, match=r"obs_mode='state'.*run_grasp_episode\(env, seeds, planner\)\.sample"):
        p.predict(torch.zeros(2, 35))
    # obs_mode="state_dict": a dict without images
    with pytest.raises(KeyError, match="without 'sensor_data'.*side_depth"):
        p.predict({"agent": {"qpos": torch.zeros(2, 9)}, "extra": {keys.PAD_FORCES: torch.ones(2, 2)}})
    # a sensor_data observation lacking a field the modalities need: named where the env puts it
    no_depth = _observation(batch, [[3.0, 3.0]] * 2)
    del no_depth["sensor_data"][keys.SIDE_CAMERA][keys.DEPTH]
    with pytest.raises(KeyError, match=r'obs\["sensor_data"\]\["side_camera"\]\["depth"\]'):
        p.predict(no_depth)
    # the reset observation: no grasp yet, both pads read 0 N (the env gives -0.0)
    with pytest.raises(ValueError, match=r"no grasp in sub-scene\(s\) \[0, 1\].*run_grasp_episode"):
        p.predict(_observation(batch, [[-0.0, -0.0], [0.0, 0.0]]))
    with pytest.raises(ValueError, match=r"no grasp in sub-scene\(s\) \[1\]"):  # one pad touching is no grasp
        p.predict(_observation(batch, [[3.0, 3.0], [4.0, 0.0]]))
    # without the forces, untouched tactile pads tell the same
    untouched = _observation(batch, [[0.0, 0.0]] * 2)
    del untouched["extra"][keys.PAD_FORCES]
    untouched["sensor_data"].update({s: {keys.DEFORMATION: torch.zeros(2, 40, 30)} for s in keys.TACTILE_SENSORS})
    with pytest.raises(ValueError, match="deformation map all zero"):
        p.predict(untouched)


@pytest.mark.sim
def test_the_envs_reset_observation_is_refused_as_no_grasp(make_task_env):
    norm = {"touch_left": {"mean": [0.0], "std": [1e-3]}}
    module = GraspStabilityModule(["touch_left"], {"touch_left": 1}, norm, image_size=32, touch_source="deformation")
    p = GraspStabilityPredictor(module, device="cpu")
    env = make_task_env(obs_mode="sensor_data")
    try:
        obs, _ = env.reset(seed=0)
        with pytest.raises(ValueError, match="no grasp"):
            p.predict(obs)
    finally:
        env.close()


def test_touch_source_mismatch_is_named():
    norm = {"touch_left": {"mean": [0.0], "std": [1e-3]}}
    module = GraspStabilityModule(["touch_left"], {"touch_left": 1}, norm, image_size=32, touch_source="deformation")
    p = GraspStabilityPredictor(module, device="cpu")
    with pytest.raises(KeyError, match="touch_source='deformation'"):
        p.predict({keys.TACTILE_LEFT_RGB: np.zeros((1, 40, 30, 3), np.uint8)})
    assert p.predict({keys.TACTILE_LEFT_DEFORMATION: np.zeros((2, 40, 30), np.float32)}).shape == (2,)


def test_ensemble_is_the_mean_of_its_members(run):
    from types import SimpleNamespace

    from lightning_module.predictor import EnsemblePredictor
    from lightning_module.select_grasps import load_predictor

    root, ckpt, pred = run
    batch = _rows(root, pred["sample_id"].tolist()[:5])
    a, b = GraspStabilityPredictor.from_checkpoint(ckpt, "cpu"), GraspStabilityPredictor.from_checkpoint(ckpt, "cpu")
    with torch.no_grad():  # a second member that disagrees: its logits shifted by +1
        [p for n, p in b.module.named_parameters() if n.endswith("bias")][-1].add_(1.0)
    pa, pb = a.predict(batch), b.predict(batch)
    assert (pb > pa).all()
    ens = EnsemblePredictor([a, b])
    np.testing.assert_allclose(ens.member_probabilities(batch), np.stack([pa, pb]), atol=1e-6)
    np.testing.assert_allclose(ens.predict(batch), (pa + pb) / 2, atol=1e-6)
    assert ens.modalities == ["depth", "vision"]
    stubs = [SimpleNamespace(modalities=["touch_both"]), SimpleNamespace(modalities=["vision", "depth"])]
    assert EnsemblePredictor(stubs).modalities == ["depth", "touch_both", "vision"]
    # select_grasps' checkpoint=: one path -> one predictor, a list -> their ensemble
    assert isinstance(load_predictor(str(ckpt), "cpu"), GraspStabilityPredictor)
    two = load_predictor([str(ckpt), str(ckpt)], "cpu")
    assert isinstance(two, EnsemblePredictor) and len(two.members) == 2
    np.testing.assert_allclose(two.predict(batch), pa, atol=1e-6)
    for bad in ([], [str(ckpt), 3], 7):
        with pytest.raises(ValueError, match="checkpoint="):
            load_predictor(bad, "cpu")
    with pytest.raises(ValueError, match="at least one"):
        EnsemblePredictor([])


def test_object_force_predictor_fits_a_datasets_known_rows_and_reads_id_and_command(tmp_path):
    from lightning_module.fake_data import make_fake_dataset
    from lightning_module.predictor import ObjectForcePredictor
    from maniskill_tactile.grasp_selection.config import SelectionConfig

    root = make_fake_dataset(tmp_path / "ds", n_samples=40, n_unknown=0, side_size=(16, 16), tactile_size=(12, 10))
    pred = ObjectForcePredictor.from_dataset(root)
    ids = np.array(sorted(pred.rule.coef), dtype=object)
    # the fake pads are squeezed 3 N harder on a held grasp, and the command is the pads' mean: more force, likelier
    lo, hi = (pred.predict({keys.OBJECT_ID: ids, keys.HOLD_FORCE: np.full(len(ids), f, np.float32)}) for f in (2.0, 9.0))
    assert lo.shape == (len(ids),) and lo.dtype == np.float32 and (hi > lo).all()
    with pytest.raises(KeyError, match="hold_force"):
        pred.predict({keys.OBJECT_ID: ids})
    # without a checkpoint the rule replaces it (the result's baseline), fitted on the dataset
    alone = SelectionConfig(force_rule={"kind": "object_force"}, dataset=str(root))
    assert (alone.baseline, alone.prior) == ("object_force", None)
    with pytest.raises(ValueError, match="give one of them"):
        SelectionConfig(force_rule={"kind": "object_force"})
    with pytest.raises(ValueError, match="force_rule.kind must be null or one of"):
        SelectionConfig(force_rule={"kind": "mass"}, dataset=str(root))


def test_object_lever_predictor_reads_each_candidates_lever_and_names_a_dataset_without_it(tmp_path):
    import h5py

    from lightning_module.predictor import ObjectForcePredictor
    from maniskill_tactile.grasp_selection.config import SelectionConfig

    root = make_fake_dataset(tmp_path / "ds", n_samples=40, n_unknown=0, side_size=(16, 16), tactile_size=(12, 10))
    pred = ObjectForcePredictor.from_dataset(root, lever=True)
    assert pred.rule.lever is not None and keys.GRASP_LEVER in pred.needs
    ids = np.array(sorted(pred.rule.coef), dtype=object)
    batch = {keys.OBJECT_ID: ids, keys.HOLD_FORCE: np.full(len(ids), 3.0, np.float32),
             keys.GRASP_LEVER: np.linspace(0.0, 0.03, len(ids)).astype(np.float32)}
    np.testing.assert_allclose(pred.predict(batch), pred.rule.probability(
        ids, batch[keys.HOLD_FORCE], batch[keys.GRASP_LEVER]), rtol=1e-6)
    with pytest.raises(KeyError, match="grasp_lever"):
        pred.predict({k: v for k, v in batch.items() if k != keys.GRASP_LEVER})
    SelectionConfig(force_rule={"kind": "object_lever"}, dataset=str(root))
    SelectionConfig(force_rule={"kind": "object_lever"}, checkpoint="x.ckpt", dataset=str(root))
    # a dataset collected before the key existed: the error names it
    for shard in (root / "shards").glob("*.h5"):
        with h5py.File(shard, "a") as f:
            del f[keys.GRASP_LEVER]
    with pytest.raises(ValueError, match="grasp_lever"):
        ObjectForcePredictor.from_dataset(root, lever=True)
    assert ObjectForcePredictor.from_dataset(root).rule.lever is None  # the plain rule does not need it


def test_product_predictor_multiplies_its_factors_and_reads_all_their_inputs(tmp_path):
    from types import SimpleNamespace

    from lightning_module.predictor import ObjectForcePredictor, ProductPredictor
    from maniskill_tactile.grasp_selection.config import SelectionConfig

    root = make_fake_dataset(tmp_path / "ds", n_samples=40, n_unknown=0, side_size=(16, 16), tactile_size=(12, 10))
    rule = ObjectForcePredictor.from_dataset(root)
    ids = np.array(sorted(rule.rule.coef), dtype=object)
    batch = {keys.OBJECT_ID: ids, keys.HOLD_FORCE: np.full(len(ids), 3.0, np.float32)}
    looks = np.linspace(0.2, 0.9, len(ids)).astype(np.float32)  # a stub "learned" factor: one P per row
    learned = SimpleNamespace(modalities=["vision"], dataset_keys={"vision": keys.SIDE_RGB}, predict=lambda b: looks)
    prod = ProductPredictor([learned, rule])
    p = prod.predict(batch)
    np.testing.assert_allclose(p, looks * rule.predict(batch), rtol=1e-6)
    assert p.dtype == np.float32 and (p <= np.minimum(looks, rule.predict(batch)) + 1e-7).all()
    assert prod.modalities == ["vision"] and prod.dataset_keys == {"vision": keys.SIDE_RGB}
    with pytest.raises(ValueError, match="at least two factors"):
        ProductPredictor([rule])
    # with a checkpoint, select_grasps' force_rule multiplies its P by the rule fitted on dataset= (the result's prior)
    both = SelectionConfig(force_rule={"kind": "object_force"}, checkpoint="x.ckpt", dataset=str(root))
    assert (both.prior, both.baseline) == ("object_force", None)
    with pytest.raises(ValueError, match="give one of them"):
        SelectionConfig(force_rule={"kind": "object_force"}, checkpoint="x.ckpt")
    with pytest.raises(ValueError, match="force_rule.kind must be null or one of"):
        SelectionConfig(force_rule={"kind": "mass"}, checkpoint="x.ckpt", dataset=str(root))
