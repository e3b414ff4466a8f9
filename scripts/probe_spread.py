"""Where grasps land along the object: the isotropic perturbation vs the along-axis spread (docs/grasps.md).

    PYTHONPATH=$PWD .venv/bin/python scripts/probe_spread.py --capture /tmp/overhead.npz --scenes 8
    PYTHONPATH=$PWD .venv/bin/python scripts/probe_spread.py --images /tmp/overhead.npz --attempts 50 [--grconvnet]

``--capture``: one reset + overhead depth render per scene for every catalog stand-in at its default scale (no
episode is simulated), saved to an npz. ``--images``: per scene, the analytic planner's grasp perturbed for
``--attempts`` attempt seeds by ``GraspPerturbation()`` (isotropic, the old default) and by
``GraspPerturbation(mode="along_axis")`` (apply_clear with the episode's pre-shaped opening, as `plan_grasp` does);
prints per object the along-axis offset from the visible centroid (median |offset| in mm, share beyond 30 mm, median
|offset| / half-length) and the share of geometrically valid grasps (open pads clear of the object, the object
between the pads, the pads' lower edge above the table). ``--grconvnet`` adds where GR-ConvNet's top-4 peaks lie.
"""

from __future__ import annotations

import argparse
import logging

import numpy as np
import torch

from maniskill_tactile.grasp.planner import (
    MIN_TCP_Z,
    PAD_HALF_HEIGHT,
    PAD_HALF_WIDTH,
    SPREAD_COMPONENTS,
    AnalyticPlanner,
    Grasp,
    GraspPerturbation,
    deproject,
    open_pads_clear,
)

PRESHAPE_MARGIN, HAND_OPEN = 0.03, 0.08  # EpisodeConfig.preshape_margin; panda_digit's full opening (m)
ELONGATED = 0.3  # GraspPerturbation.min_elongation: footprints with an axis to spread along


def capture(out: str, scenes: int) -> None:
    import maniskill_tactile  # noqa: F401  (registers the task)
    from maniskill_tactile import keys
    from maniskill_tactile.envs.factory import make_env
    from maniskill_tactile.objects import get_spec
    from maniskill_tactile.objects.catalog import object_ids

    res = {}
    for oid in object_ids():
        scale = get_spec(oid).default_scale
        env = make_env(oid, scale, mesh_source="proxy", obs_mode="none", control_mode="pd_joint_pos",
                       tactile=dict(backend="raycast"))
        base, ds = env.unwrapped, []
        for s in range(scenes):
            base.reset(seed=[s])
            ds.append(base.capture_overhead_depth()[keys.DEPTH][0].cpu().numpy().astype(np.float32))
        cam = base.overhead_camera_params()
        res |= {f"{oid}|depth": np.stack(ds), f"{oid}|k": cam["intrinsic"][0].cpu().numpy(),
                f"{oid}|c2w": cam["cam2world"][0].cpu().numpy(), f"{oid}|scale": np.array(scale)}
        env.close()
        print(oid, scale, flush=True)
    np.savez_compressed(out, **res)


def open_width(g: Grasp) -> torch.Tensor:
    """The episode's pre-shaped opening (`episode._open_width`)."""
    return (g.width + PRESHAPE_MARGIN).clamp(max=HAND_OPEN)


def valid(g: Grasp, pts: torch.Tensor) -> torch.Tensor:
    """[B] bool: pads clear on the way down, object between the pads (above their lower edge), lower edge above the
    table (`MIN_TCP_Z`)."""
    ow = open_width(g)
    c, s = torch.cos(g.yaw), torch.sin(g.yaw)
    rel = pts[..., :2] - g.center[:, None, :2]
    across = (rel[..., 0] * c[:, None] + rel[..., 1] * s[:, None]).abs()
    along = (-rel[..., 0] * s[:, None] + rel[..., 1] * c[:, None]).abs()
    edge = (g.center[:, 2] - PAD_HALF_HEIGHT)[:, None]
    z = torch.nan_to_num(pts[..., 2], nan=-1.0)
    between = ((across < ow[:, None] / 2) & (along <= PAD_HALF_WIDTH) & (z > edge) & (z > 0.004)).any(1)
    return open_pads_clear(g, pts, ow) & between & (g.center[:, 2] >= MIN_TCP_Z - 1e-6)


def analyse(path: str, attempts: int, grconvnet: bool) -> None:
    data = np.load(path)
    oids = list(dict.fromkeys(k.split("|")[0] for k in data.files))
    planner = AnalyticPlanner()
    modes = {"isotropic": GraspPerturbation(), "along_axis": GraspPerturbation(mode="along_axis")}
    gr = None
    if grconvnet:
        from maniskill_tactile.grasp.grconvnet import GRConvNetPlanner
        gr = GRConvNetPlanner()
    rows, pooled = [], {m: {"off": [], "frac": [], "ok": [], "comp": []} for m in modes}
    pooled_gr = []
    for oid in oids:
        depth_all = torch.as_tensor(data[f"{oid}|depth"])
        k, c2w = torch.as_tensor(data[f"{oid}|k"])[None], torch.as_tensor(data[f"{oid}|c2w"])[None]
        per = {m: {"off": [], "frac": [], "ok": [], "comp": []} for m in modes}
        elong, half, gr_frac = [], [], []
        for sc in range(depth_all.shape[0]):
            depth = depth_all[sc:sc + 1]
            g = planner.plan(depth, k, c2w)
            seen = torch.where((depth > 0) & torch.isfinite(depth), depth, torch.full_like(depth, float("nan")))
            pts1 = deproject(seen, k, c2w).flatten(1, 2)
            obj = torch.nan_to_num(pts1[..., 2], nan=-1.0) > 0.004
            xy = pts1[..., :2][obj].mean(0)[None]  # the visible centroid (`episode.visible_centroid`)
            g.object_xy = xy
            elong.append(float(g.footprint.elongation[0]))
            half.append(float(g.half_length()[0]))
            b = attempts
            rep = planner.plan(depth.expand(b, -1, -1), k.expand(b, -1, -1), c2w.expand(b, -1, -1))
            rep.object_xy = xy.expand(b, -1)
            pts = pts1.expand(b, -1, -1)
            seeds = [1000 * sc + i for i in range(b)]
            for m, p in modes.items():
                out, _ = p.apply_clear(rep, seeds, pts, open_width)
                off = out.along_offset()
                per[m]["off"].append(off)
                per[m]["frac"].append(off / out.half_length())
                per[m]["ok"].append(valid(out, pts))
                per[m]["comp"].append(out.spread)
            if gr is not None:
                for q in gr.top_k(depth, k, c2w, k=4):
                    q.object_xy = xy
                    gr_frac.append(float(q.along_offset()[0] / q.half_length()[0]))
        el = float(np.median(elong))
        line = [oid, f"{float(data[f'{oid}|scale']):.1f}", f"{2 * np.median(half) * 1e3:.0f}", f"{el:.2f}"]
        for m in modes:
            off = torch.cat(per[m]["off"]).abs() * 1e3
            frac = torch.cat(per[m]["frac"]).abs()
            ok = torch.cat(per[m]["ok"]).float()
            line += [f"{off.median():.1f}", f"{(off > 30).float().mean() * 100:.0f}", f"{frac.median():.2f}",
                     f"{ok.mean() * 100:.0f}"]
            if el >= ELONGATED:
                for key in ("off", "frac", "ok", "comp"):
                    pooled[m][key] += per[m][key]
        if gr is not None:
            line.append(f"{np.median(np.abs(gr_frac)):.2f}")
            if el >= ELONGATED:
                pooled_gr += gr_frac
        rows.append(line)
    head = ["object", "scale", "length mm", "elong."]
    for m in modes:
        head += [f"{m} med mm", f"{m} >30mm %", f"{m} med frac", f"{m} valid %"]
    if gr is not None:
        head.append("GR-ConvNet top-4 med frac")
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for line in rows:
        print("| " + " | ".join(line) + " |")
    print(f"\npooled over the elongated footprints (elongation >= {ELONGATED}):")
    for m in modes:
        off = torch.cat(pooled[m]["off"]).abs() * 1e3
        frac = torch.cat(pooled[m]["frac"]).abs()
        ok = torch.cat(pooled[m]["ok"]).float()
        comp = torch.cat(pooled[m]["comp"])
        q = [f"{float(off.quantile(x)):.1f}" for x in (0.25, 0.5, 0.75, 0.9)]
        share = ", ".join(f"{n} {float((comp == i).float().mean()) * 100:.0f}%" for i, n in enumerate(SPREAD_COMPONENTS))
        print(f"  {m}: n={len(off)} |offset| mm quartiles/p90 {q}; > 30 mm {float((off > 30).float().mean()) * 100:.1f}%; "
              f"|offset|/half-length median {float(frac.median()):.2f}, > 0.5 {float((frac > 0.5).float().mean()) * 100:.0f}%; "
              f"valid {float(ok.mean()) * 100:.1f}%; components: {share if m != 'isotropic' else '-'}")
    if pooled_gr:
        f = np.abs(pooled_gr)
        print(f"  GR-ConvNet top-4 peaks: n={len(f)} |offset|/half-length quartiles "
              f"{np.round(np.quantile(f, [0.25, 0.5, 0.75]), 2).tolist()}, > 0.5 {np.mean(f > 0.5) * 100:.0f}%")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--capture", default=None, help="render the overhead images into this npz")
    p.add_argument("--scenes", type=int, default=8, help="--capture: reset seeds 0..scenes-1 per object")
    p.add_argument("--images", default=None, help="analyse the overhead images of this npz")
    p.add_argument("--attempts", type=int, default=50, help="attempt seeds per scene and mode")
    p.add_argument("--grconvnet", action="store_true", help="also where GR-ConvNet's top-4 peaks lie")
    args = p.parse_args()
    torch.set_num_threads(1)
    logging.basicConfig(level=logging.ERROR)
    if args.capture:
        capture(args.capture, args.scenes)
    if args.images:
        analyse(args.images, args.attempts, args.grconvnet)


if __name__ == "__main__":
    main()
