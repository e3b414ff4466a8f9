"""Training throughput of the fusion model per modality set, and the paper ablation's wall time extrapolated.

    .venv/bin/python scripts/bench_train.py                 # CPU, 2 threads, 64 and 224 px, all 9 sets
    .venv/bin/python scripts/bench_train.py --device cuda   # the same on a GPU

A step = Preprocess (resize + normalise raw dataset-shaped inputs: side 224x224, tactile 160x120) + forward +
backward + Adam on one batch, timed after a warm-up step (first-touch allocation excluded). Eval = no-grad
forward. The ablation extrapolation assumes per run: epochs x 0.8 N training samples, a validation pass over the
0.2 N test split each epoch, the final test pass and an unknown-object pass (--unknown samples); data loading is
not included (measured separately on the fake dataset below, single process). Last line:
``train_samples_per_s_224=<x>`` for the full V+D+T(B) set on the benchmarked device.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import torch

from lightning_module.module import GraspStabilityModule

SETS = {
    "vision": ["vision"], "depth": ["depth"], "touch_left": ["touch_left"], "touch_both": ["touch_left", "touch_right"],
    "vision_depth": ["depth", "vision"], "vision_touch_left": ["touch_left", "vision"],
    "vision_touch_both": ["touch_left", "touch_right", "vision"],
    "depth_touch_both": ["depth", "touch_left", "touch_right"],
    "vision_depth_touch_both": ["depth", "touch_left", "touch_right", "vision"],
}
N_BUDGETS = (1000, 2500, 5000, 10000)
RAW = {"vision": (3, 224, 224), "depth": (1, 224, 224), "touch_left": (3, 160, 120), "touch_right": (3, 160, 120)}


def fake_batch(mods, b, device):
    out = {}
    for m in mods:
        c, h, w = RAW[m]
        out[m] = (torch.randint(0, 256, (b, c, h, w), dtype=torch.uint8) if c == 3 else torch.rand(b, 1, h, w))
        out[m] = out[m].to(device)
    out["label"] = torch.randint(0, 2, (b,), device=device).float()
    return out


def sync(device):
    if device.type == "cuda":
        torch.cuda.synchronize()


def bench(mods, size, batch, steps, device):
    norm = {m: {"mean": [0.5] * RAW[m][0], "std": [0.25] * RAW[m][0]} for m in mods}
    module = GraspStabilityModule(mods, {m: RAW[m][0] for m in mods}, norm, image_size=size).to(device)
    opt = module.configure_optimizers()
    data = fake_batch(mods, batch, device)

    def step():
        loss = module.model_step(data, train=True)[0]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    module.train()
    step()
    sync(device)
    t = time.perf_counter()
    for _ in range(steps):
        step()
    sync(device)
    train_sps = steps * batch / (time.perf_counter() - t)
    module.eval()
    with torch.no_grad():
        module(data)
        sync(device)
        t = time.perf_counter()
        for _ in range(steps):
            module(data)
        sync(device)
    eval_sps = steps * batch / (time.perf_counter() - t)
    return train_sps, eval_sps


def run_hours(train_sps, eval_sps, epochs, unknown):
    total = 0.0
    for n in N_BUDGETS:
        train_s = epochs * 0.8 * n / train_sps
        eval_s = (epochs * 0.2 * n + 0.2 * n + unknown) / eval_sps
        total += 3 * (train_s + eval_s)  # three folds
    return total / 3600


def loader_throughput(size_side=224, n=48):
    from lightning_module.data import GraspDataModule
    from lightning_module.fake_data import make_fake_dataset

    with tempfile.TemporaryDirectory() as d:
        make_fake_dataset(d, n_samples=n, n_unknown=0, side_size=(size_side, size_side), rows_per_shard=24)
        dm = GraspDataModule(d, SETS["vision_depth_touch_both"], batch_size=16, norm_samples=8, test_fraction=0.5,
                             n_folds=1)
        dm.setup()
        t = time.perf_counter()
        k = sum(len(b["label"]) for b in dm.train_dataloader())
        return k / (time.perf_counter() - t)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--sizes", type=int, nargs="+", default=[64, 224])
    p.add_argument("--batch", type=int, nargs="+", default=[32, 8], help="batch per size (CPU: small at 224)")
    p.add_argument("--steps", type=int, default=2)
    p.add_argument("--sets", nargs="+", default=list(SETS))
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--unknown", type=int, default=1000, help="unknown-object samples evaluated per run")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    device = torch.device(a.device)
    batches = dict(zip(a.sizes, a.batch + [a.batch[-1]] * (len(a.sizes) - len(a.batch)), strict=False))
    print(f"device={device} threads={torch.get_num_threads()} torch={torch.__version__} steps={a.steps} "
          f"(timed after one warm-up step)")
    last = {}
    for size in a.sizes:
        total_h = 0.0
        for name in a.sets:
            tr, ev = bench(SETS[name], size, batches[size], a.steps, device)
            h = run_hours(tr, ev, a.epochs, a.unknown)
            total_h += h
            if name == "vision_depth_touch_both":
                last[size] = tr
            print(f"size={size} batch={batches[size]} modality={name:<24} trunks={len(SETS[name])} "
                  f"train_samples_per_s={tr:8.2f} eval_samples_per_s={ev:8.2f} 12_runs_h={h:8.2f}", flush=True)
        if set(a.sets) == set(SETS):
            print(f"size={size}: full ablation (9 sets x N {N_BUDGETS} x 3 folds, {a.epochs} epochs) "
                  f"extrapolated wall time = {total_h:.1f} h on {device} (one process, data loading excluded)")
    print(f"data loading (fake dataset, side 224 + tactile 160x120, V+D+T(B), 1 process): "
          f"{loader_throughput():.1f} samples/s")
    if 224 in last:
        print(f"train_samples_per_s_224={last[224]:.2f}")


if __name__ == "__main__":
    main()
