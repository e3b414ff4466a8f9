"""Callbacks and loggers from their config groups (conf/callbacks/, conf/logger/), and resuming a killed run:
`ckpt_path=last` continues from checkpoints/last.ckpt and, from an epoch-end checkpoint, ends with the weights of
an uninterrupted run bit for bit (CPU, deterministic, one process)."""

import importlib.util
import os
import signal
import subprocess
import sys
import warnings
from pathlib import Path

import pandas as pd
import pytest
import pytorch_lightning as pl
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import get_class, instantiate

from lightning_module.fake_data import make_fake_dataset
from lightning_module.train import CheckFirst, check_config, train

CONF = Path(__file__).resolve().parents[1] / "conf"
# 48 training rows / batch 8 = 6 steps an epoch, 2 epochs; dropout and a per-step cosine schedule, so the RNG
# states, the optimizer's moments and the scheduler all have to come back for the weights to match. The force
# modality (no image trunk) keeps the three runs within seconds.
RUN = ["modality=force", "data.batch_size=8", "data.num_workers=0", "data.norm_samples=8", "trainer.max_epochs=2",
       "trainer.accelerator=cpu", "trainer.deterministic=true", "torch_threads=2", "trainer.enable_progress_bar=false",
       "trainer.enable_model_summary=false", "model.dropout=0.5", "model.lr_schedule=cosine"]
LOGGERS = {"csv": None, "tensorboard": "tensorboard", "wandb": "wandb", "mlflow": "mlflow"}  # option: its package


class KillAt(pl.Callback):
    """SIGKILLs its own process at the end of training step `step`: nothing is cleaned up or saved, as when a node
    dies or a scheduler preempts the job without warning."""

    def __init__(self, step: int):
        self.step = step

    def on_train_batch_end(self, trainer, *args) -> None:
        if trainer.global_step == self.step:
            os.kill(os.getpid(), signal.SIGKILL)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return make_fake_dataset(tmp_path_factory.mktemp("ds"), n_samples=60, n_unknown=10, side_size=(32, 32),
                             tactile_size=(40, 30), rows_per_shard=25)


def _cfg(overrides):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("train", overrides=overrides)


def _killed_run(data, out: Path, step: int, *extra: str) -> dict:
    """The CLI run killed at `step`; its last.ckpt."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run(
        [sys.executable, "-m", "lightning_module.train", f"data.root={data}", f"hydra.run.dir={out}", *RUN, *extra,
         "+callbacks.kill._target_=test_resume.KillAt", f"+callbacks.kill.step={step}"],
        cwd=out.parent, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == -signal.SIGKILL, done.stderr[-3000:]
    assert not (out / "metrics.json").exists()
    return torch.load(out / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)


def _weights(metrics: dict) -> dict:
    return torch.load(metrics["checkpoint"], map_location="cpu", weights_only=True)["state_dict"]


def test_a_run_killed_mid_epoch_resumes_from_its_epoch_end_checkpoint_to_the_uninterrupted_weights(data, tmp_path):
    whole = train(_cfg([f"data.root={data}", f"output_dir={tmp_path / 'whole'}", *RUN]))
    killed = tmp_path / "killed"
    last = _killed_run(data, killed, 8)  # mid-epoch 1 (steps 7..12)
    assert (last["epoch"], last["global_step"]) == (0, 6)  # epoch 0's end: the partial epoch 1 is run again
    assert last["optimizer_states"] and last["lr_schedulers"] and last["callbacks"]  # full state, tensors + plain data

    resumed = train(_cfg([f"data.root={data}", f"output_dir={killed}", *RUN, "ckpt_path=last"]))
    a, b = _weights(whole), _weights(resumed)
    assert a.keys() == b.keys()
    assert not [k for k in a if not torch.equal(a[k], b[k])]  # exact: the same float ops in the same order
    assert resumed["test"] == whole["test"] and resumed["epochs"] == whole["epochs"] == 2
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "whole" / "predictions.csv"),
                                  pd.read_csv(killed / "predictions.csv"))
    # the killed run's log is kept beside the resumed run's, which starts at the checkpoint's next epoch
    assert len(list((killed / "csv").glob("metrics.before_resume_*.csv"))) == 1
    assert pd.read_csv(killed / "csv" / "metrics.csv")["epoch"].min() == 1


@pytest.mark.slow  # 12-25 s here: two more runs, to show a limit
def test_a_mid_epoch_checkpoint_resumes_the_step_count_but_not_the_interrupted_epochs_batches(data, tmp_path):
    # what is NOT guaranteed (docs/training.md, "Resuming"): the loader has no state_dict, so Lightning restarts the
    # interrupted epoch's data from a new shuffle, trains only its remaining number of batches, and warns
    mid = ["callbacks.last_checkpoint.every_n_train_steps=2"]
    whole = train(_cfg([f"data.root={data}", f"output_dir={tmp_path / 'whole'}", *RUN, *mid]))
    last = _killed_run(data, tmp_path / "killed", 9, *mid)
    assert (last["epoch"], last["global_step"]) == (1, 8)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        resumed = train(_cfg([f"data.root={data}", f"output_dir={tmp_path / 'killed'}", *RUN, *mid, "ckpt_path=last"]))
    assert any("your dataloader is not resumable" in str(w.message) for w in caught)
    final = torch.load(tmp_path / "killed" / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)
    assert final["global_step"] == 12 and resumed["epochs"] == 2
    a, b = _weights(whole), _weights(resumed)
    assert not all(torch.equal(a[k], b[k]) for k in a)  # flips when the loader becomes resumable: update the docs


def test_the_groups_compose_and_every_target_is_a_lightning_class():
    cfg = _cfg(["output_dir=/tmp/x"])
    assert list(cfg.callbacks) == ["model_checkpoint", "last_checkpoint"] and list(cfg.logger) == ["csv"]
    cfg = _cfg(["output_dir=/tmp/x", "callbacks=[default,early_stopping,lr_monitor,rich_progress_bar]",
                f"logger=[{','.join(LOGGERS)}]", "~callbacks.last_checkpoint"])
    assert list(cfg.callbacks) == ["model_checkpoint", "early_stopping", "lr_monitor", "rich_progress_bar"]
    assert list(cfg.logger) == list(LOGGERS)
    assert cfg.logger.wandb.offline and cfg.logger.mlflow.tracking_uri == "file:/tmp/x/mlruns"  # no network
    for name, c in cfg.callbacks.items():  # every callback option builds here (rich is a dependency of this project)
        assert isinstance(instantiate(c), pl.Callback), name
    for c in cfg.logger.values():  # the loggers that need a package are built (or refused) below
        assert issubclass(get_class(c._target_), pl.loggers.Logger), c._target_
    assert not _cfg(["output_dir=/tmp/x", "logger=[]"]).get("logger")  # no logger: train passes logger=False


@pytest.mark.parametrize("name", list(LOGGERS))
def test_each_logger_builds_offline_or_names_its_package(data, tmp_path, name):
    cfg = _cfg([f"data.root={data}", f"output_dir={tmp_path}", f"logger=[{name}]"])
    package = LOGGERS[name]
    if package is None or importlib.util.find_spec(package):
        check_config(cfg)
        logger = instantiate(cfg.logger[name])
        logger.log_metrics({"train/loss": 0.5}, step=0)
        logger.finalize("success")
        assert any(tmp_path.iterdir())  # written under the run folder, nothing sent anywhere
        return
    with pytest.raises(ModuleNotFoundError, match=f"logger.{name} .* needs the {package} package.*pip install {package}"):
        check_config(cfg)
    with pytest.raises(SystemExit, match=f"pip install {package}"):  # the CLI's one line, before the run folder
        CheckFirst().on_run_start(cfg)
    assert not any(tmp_path.iterdir())


def test_the_callback_options_refuse_what_would_leak_or_lose_the_model(data, tmp_path):
    over = [f"data.root={data}", f"output_dir={tmp_path}", *RUN]
    with pytest.raises(ValueError, match="callbacks.early_stopping needs a validation split"):
        train(_cfg([*over, "callbacks=[default,early_stopping]"]))
    with pytest.raises(ValueError, match="callbacks.model_checkpoint is missing"):
        check_config(_cfg([*over, "callbacks=[early_stopping]"]))
    with pytest.raises(FileNotFoundError, match="ckpt_path=.*nope.ckpt: no such file"):
        check_config(_cfg([*over, f"ckpt_path={tmp_path / 'nope.ckpt'}"]))
    m = train(_cfg([*over, "trainer.max_epochs=3", "data.val_fraction=0.25",
                    "callbacks=[default,early_stopping,lr_monitor]", "callbacks.early_stopping.patience=1"]))
    log = pd.read_csv(tmp_path / "csv" / "metrics.csv")
    assert "lr-Adam" in log and 1 <= m["epochs"] <= 3 and (tmp_path / "checkpoints" / "last.ckpt").is_file()
