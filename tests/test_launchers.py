"""The launcher presets of conf/hydra/launcher/ (docs/cluster.md): what they ask SLURM and Ray for, and sweeps
through submitit's local executor (every job its own process, as on a cluster): a 2-shard collection + merge, a
2-job training ablation, and a failing job failing the sweep. Ray tests skip without hydra-ray-launcher."""

from __future__ import annotations

import importlib.util
import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate
from test_collect import REPO, TINY, conf_dir, tiny_dataset  # noqa: F401  (rootdir import; fixtures)

from lightning_module.fake_data import make_fake_dataset
from maniskill_tactile import CONFIG_DIR
from maniskill_tactile.dataset import validate

HAS_RAY = importlib.util.find_spec("hydra_plugins.hydra_ray_launcher") is not None
needs_ray = pytest.mark.skipif(not HAS_RAY, reason="hydra-ray-launcher not installed (pip install -e .[cluster])")


def _compose(app: str, *overrides: str):
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base=None):
        return compose(app, overrides=list(overrides), return_hydra_config=True)


def _run(cwd: Path, module: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600)


# --- what the presets ask for -------------------------------------------------------------------------------------
SBATCH = {
    "slurm_gpu": ["--gpus-per-node=1", "--ntasks-per-node=1", "--cpus-per-task=8", "--mem=32GB", "--time=60"],
    "slurm_cpu": ["--ntasks-per-node=1", "--cpus-per-task=4", "--mem=8GB", "--time=120"],
}


@pytest.mark.parametrize("app", ["train", "collect"])
@pytest.mark.parametrize("preset", list(SBATCH))
def test_slurm_presets_give_sbatch_their_resources(app, preset, tmp_path, monkeypatch):
    import submitit

    bin_dir = tmp_path / "bin"  # submitit's SLURM executor refuses to start where it finds no srun
    bin_dir.mkdir()
    (bin_dir / "srun").write_text("#!/bin/sh\nexit 1\n")
    (bin_dir / "srun").chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}:{os.environ['PATH']}")
    scripts = []

    def submit(executor, fn, *args):  # in place of sbatch: keep the script the plugin's own launch() built
        scripts.append(executor._executor._make_submission_file_text("python job", "uid"))
        return []

    monkeypatch.setattr(submitit.AutoExecutor, "map_array", submit)
    cfg = _compose(app, f"hydra/launcher={preset}", f"hydra.sweep.dir={tmp_path / 'sweep'}")
    launcher = instantiate(cfg.hydra.launcher)
    launcher.config = cfg  # what setup() would give it; launch() reads only the sweep dir of it
    launcher.launch([["seed=1"]], 0)
    lines = {line.split()[1] for line in scripts[0].splitlines() if line.startswith("#SBATCH")}
    assert set(SBATCH[preset]) <= lines, lines
    assert any(x.startswith("--gpus") for x in lines) == (preset == "slurm_gpu")
    assert f"--output={tmp_path / 'sweep'}/.submitit/%j/%j_0_log.out" in lines  # logs beside the jobs' outputs


def test_the_plugins_own_names_still_compose():
    # the presets extend submitit_slurm / submitit_local / ray, so none of conf/ may shadow those names
    assert not {"submitit_slurm", "submitit_local", "ray", "ray_aws"} & {
        p.stem for p in (CONFIG_DIR / "hydra" / "launcher").glob("*.yaml")}
    local = _compose("train", "hydra/launcher=submitit_local").hydra.launcher
    assert local._target_.endswith("submitit_launcher.LocalLauncher")


@needs_ray
@pytest.mark.parametrize("app", ["train", "collect"])
def test_ray_presets_ask_for_one_gpu_per_training_job(app):
    gpu = _compose(app, "hydra/launcher=ray_gpu").hydra.launcher
    cpu = _compose(app, "hydra/launcher=ray_cpu").hydra.launcher
    assert gpu._target_.endswith("ray_launcher.RayLauncher") and cpu._target_ == gpu._target_
    assert gpu.ray.remote.num_gpus == 1 and gpu.ray.remote.num_cpus == 8
    assert "num_gpus" not in cpu.ray.remote and cpu.ray.remote.num_cpus == 4


# --- sweeps through the local executor ----------------------------------------------------------------------------
def _collect_sweep(conf_dir: Path, out: Path, launcher: str, *args: str) -> subprocess.CompletedProcess:  # noqa: F811
    return _run(REPO, "maniskill_tactile.collect", "-m", f"hydra.searchpath=[file://{conf_dir}]", "objects=tiny",
                f"hydra/launcher={launcher}", f"out={out}", *TINY, *args)


def _merged_and_valid(conf_dir: Path, out: Path, reference: Path) -> None:  # noqa: F811
    done = _run(REPO, "maniskill_tactile.collect.merge", f"hydra.searchpath=[file://{conf_dir}]", "objects=tiny",
                f"out={out}", *TINY)
    assert done.returncode == 0, done.stderr[-3000:]
    assert validate.main([str(out), "--deep"]) == 0
    # the same dataset as one process collecting everything: sharding changes where work runs, not what it gives
    assert (out / "index.csv").read_text() == (reference / "index.csv").read_text()


def test_submitit_local_runs_a_two_shard_collection_then_merge(conf_dir, tiny_dataset, tmp_path):  # noqa: F811
    out = tmp_path / "sharded"
    done = _collect_sweep(conf_dir, out, "submitit_local", "shard=0,1", "num_shards=2")
    assert done.returncode == 0, done.stderr[-3000:]
    assert not (out / "index.csv").exists()  # shard jobs do not merge
    (sweep,) = (out / "logs").glob("multirun-*")  # one sweep dir for both jobs (one ${now} for the sweep)
    for k in (0, 1):
        assert (sweep / f"shard{k}" / ".hydra" / "overrides.yaml").read_text().count(f"shard={k}") == 1
    assert len(list(sweep.glob(".submitit/*/*_0_result.pkl"))) == 2  # each job ran in a process of its own
    _merged_and_valid(conf_dir, out, tiny_dataset)


def _errors():
    from lightning_module.predictor import CheckpointError
    from maniskill_tactile.collect.settings import ConfigError
    from maniskill_tactile.dataset.shards import CorruptShardError
    from maniskill_tactile.dataset.validate import DatasetError

    return [ConfigError("shard", 2, "an integer < num_shards"), DatasetError(Path("d"), ["index.csv: no rows"]),
            CorruptShardError(Path("s.h5"), "truncated"), CheckpointError(Path("m.ckpt"), "no state_dict")]


@pytest.mark.parametrize("error", _errors(), ids=lambda e: type(e).__name__)
def test_errors_survive_the_trip_back_from_a_job(error):
    # joblib, submitit and Ray pickle a failed job's exception back to the sweep: one that cannot be unpickled
    # arrives as "TypeError: __init__() missing ... arguments" (joblib: BrokenProcessPool), its message lost
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is type(error) and str(back) == str(error)


@pytest.mark.slow  # ~30 s on 2 cores: a launcher and two jobs, each its own Python process
def test_a_failing_job_fails_the_sweep_and_the_others_keep_their_work(conf_dir, tmp_path):  # noqa: F811
    out = tmp_path / "bad"
    done = _collect_sweep(conf_dir, out, "submitit_local", "shard=0,2", "num_shards=2")  # shard 2 of 2: no such part
    assert done.returncode != 0
    assert "shard=2 is invalid" in done.stderr, done.stderr[-3000:]  # the job's own message, through the launcher
    assert list((out / "shards").glob("*.h5"))  # job 0 finished before the sweep reported job 1


@pytest.mark.slow  # ~40 s on 2 idle cores (each job imports torch and Lightning); ~80 s under load
def test_submitit_local_runs_a_two_job_training_ablation(tmp_path):
    ds = make_fake_dataset(tmp_path / "ds", n_samples=60, n_unknown=10, side_size=(32, 32), tactile_size=(40, 30),
                           rows_per_shard=25)
    done = _run(tmp_path, "lightning_module.train", "-m", "hydra/launcher=submitit_local",
                "modality=vision,touch_left", f"data.root={ds}", "image_size=32", "data.batch_size=8",
                "data.num_workers=0", "data.norm_samples=8", "trainer=cpu", "trainer.max_epochs=1",
                "trainer.enable_progress_bar=false", "trainer.enable_model_summary=false", "torch_threads=1")
    assert done.returncode == 0, done.stderr[-3000:]
    (sweep,) = (tmp_path / "multirun").glob("*")  # train.yaml's hydra.sweep.dir, relative to where it ran
    for num, name in enumerate(["vision", "touch_left"]):
        run = sweep / f"{num}_{name}_nNone_fold0"
        m = json.loads((run / "metrics.json").read_text())
        assert m["modality"] == name and m["test"]["n"] > 0
        assert (run / "checkpoints" / "model.ckpt").is_file()


@needs_ray
@pytest.mark.slow  # ~60 s: starts a local Ray instance
def test_ray_runs_a_two_shard_collection(conf_dir, tiny_dataset, tmp_path):  # noqa: F811
    out = tmp_path / "ray"
    done = _collect_sweep(conf_dir, out, "ray_cpu", "shard=0,1", "num_shards=2",
                          "hydra.launcher.ray.remote.num_cpus=1", "+hydra.launcher.ray.init.num_cpus=2")
    assert done.returncode == 0, done.stderr[-3000:]
    _merged_and_valid(conf_dir, out, tiny_dataset)


@needs_ray
@pytest.mark.slow  # ~35 s: starts a local Ray instance
def test_ray_gives_each_job_its_own_gpu(tmp_path):
    # Ray counts GPUs as a resource: 2 declared on a CPU-only machine show how it deals them out to the jobs
    (tmp_path / "conf").mkdir()
    (tmp_path / "conf" / "probe.yaml").write_text("x: 0\n")
    (tmp_path / "probe.py").write_text(
        "import os, time\nimport hydra\n\n\n@hydra.main(config_path='conf', config_name='probe', version_base=None)\n"
        "def probe(cfg):\n    t = time.time()\n    time.sleep(5)\n"
        "    print(f\"PROBE {cfg.x} {t} {time.time()} [{os.environ['CUDA_VISIBLE_DEVICES']}]\", flush=True)\n\n\n"
        "probe()\n")
    done = subprocess.run(
        [sys.executable, "probe.py", "-m", "x=1,2,3,4", f"hydra.searchpath=[file://{CONFIG_DIR}]",
         "hydra/launcher=ray_gpu", "hydra.launcher.ray.remote.num_cpus=1", "+hydra.launcher.ray.init.num_gpus=2",
         "+hydra.launcher.ray.init.num_cpus=4", "hydra.sweep.dir=sweep"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300, env={**os.environ, "RAY_DEDUP_LOGS": "0"})
    assert done.returncode == 0, done.stderr[-3000:]
    jobs = {}  # x -> (start, end, CUDA_VISIBLE_DEVICES) from the lines Ray forwards from its workers
    for line in (done.stdout + done.stderr).splitlines():
        if "PROBE " in line:
            x, t0, t1, dev = line.split("PROBE ", 1)[1].split()[:4]
            jobs[x] = (float(t0), float(t1), dev.split("]")[0].strip("["))
    assert sorted(jobs) == ["1", "2", "3", "4"], done.stdout[-2000:]
    assert {d for _, _, d in jobs.values()} <= {"0", "1"}  # one GPU each, never none or both
    together = [(a, b) for a in jobs.values() for b in jobs.values() if a is not b and a[0] < b[1] and b[0] < a[1]]
    assert together and all(a[2] != b[2] for a, b in together), jobs  # jobs at the same time: never the same GPU
