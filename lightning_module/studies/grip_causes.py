"""Which physical causes decide a grasp *within* one object, and which sensor can see them?

For every sample of a recorded dataset it computes, from what the dataset already holds:
  hold force   the commanded hold force (N), drawn per attempt; a force reading sees it
  pad force    the weaker pad's measured force at the capture (N); the `force` modality's input
  lever arm    horizontal distance (mm) from the object's centre of mass to the line through both contacts (the
               grasp centre along its closing direction): gravity's torque about that line is mass x g x lever
               arm, which turns the object in the grip or makes it slip during the lift; vision sees where the
               grasp lies on the object
  print area   the left pad's deformed area (mm^2, > 0.1 mm) at the capture: an edge or a rim gives a thin strip,
               a face a large patch; touch sees it
  visible lever the same distance (mm) from the object's visible centroid in the overhead depth image the grasp was
               planned on (`keys.GRASP_LEVER`; older datasets lack it): what a robot knows of it
  print area beyond the force's
               the residual of log(print area) after a per-object line in log(weaker pad force): under the pressure
               gel a larger force also prints a larger area, so this is the contact's shape (edge vs face) at a
               given force
and, on a dataset collected with the lift probe (the ``probe_*`` columns, shear on):
  probe moment the moment (mN m) the left pad's shear field carries about its print's centroid after the small
               lift: the object's weight x lever, halved, up to what friction holds (`env.hand_load`)
  probe moment per force
               that moment over the weaker pad's force at the probe (mm): near mu x r_eff the pad is at its grip's
               limit and the object turns
  probe print shift
               how far (mm) the left print's pressure centroid moved from the capture to the probe: slip or turn in
               the first centimetre (the gel's diagonal where the probe's print is empty)
and reports each one's AUROC for the outcome (the lift label, or the pose-stable one) among the samples of one
object (0.5 = no information; a value below 0.5 means more of it predicts failure), averaged over the objects whose samples hold both classes, with a
95 % interval that resamples whole objects. Nothing is scripted: the outcomes are PhysX's. With the visible lever
it also compares the per-object force rule (`baselines.ObjectForceRule`) with and without its lever term on the
trainer's folds: within-object AUROC and log loss of the test rows.

Within one object the commanded force may still decide everything; so the same AUROCs are also taken within
(object, force bin) cells: the rows of one object whose hold force lies in one bin (multiples of the force a centred
grasp needs, `keys.NEED_FORCE`, where the dataset has it; else the object's quartiles; `baselines.force_bins`), with
the objects that have a bin holding both outcomes (20-80 % success) counted: where the force leaves the outcome
open, something else must decide. ``--label stable`` studies the pose-stable label instead of the lift label.

Usage: python -m lightning_module.studies.grip_causes DATASET [--out FILE.md] [--split known|unknown|all]
       [--label lift|stable]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lightning_module.baselines import (
    NEED_MULTIPLES,
    auroc,
    fit_coulomb_rule,
    fit_object_threshold_rule,
    force_bins,
    mixed_bins,
    predict_object_majority,
    within_bin_aurocs,
    within_object_aurocs,
)
from lightning_module.folds import fold_splits
from maniskill_tactile import keys
from maniskill_tactile.dataset.index import read_index
from maniskill_tactile.dataset.shards import ShardReader
from maniskill_tactile.grasp.episode import GRAVITY, EpisodeConfig
from maniskill_tactile.grasp_selection.results import object_bootstrap
from maniskill_tactile.objects.builder import prepare_object
from maniskill_tactile.objects.catalog import get_spec
from maniskill_tactile.tactile.config import TactileSensorConfig

MEASURED = ("hold_force", "pad_force", "lever_arm", "print_area")  # read or computed per sample
FEATURES = (*MEASURED, "area_beyond_force")  # ... and derived from them per object
PROBE_FEATURES = ("probe_moment", "probe_moment_per_force", "probe_print_shift")  # with the lift probe's columns
UNITS = {"hold_force": "N", "pad_force": "N", "lever_arm": "mm", "print_area": "mm²", "area_beyond_force": "log",
         "visible_lever": "mm", "probe_moment": "mN m", "probe_moment_per_force": "mm", "probe_print_shift": "mm"}
NAMES = {"hold_force": "hold force (commanded)", "pad_force": "weaker pad's force at capture",
         "lever_arm": "lever arm of the centre of mass", "print_area": "left print area",
         "area_beyond_force": "print area beyond the force's", "visible_lever": "lever of the visible centroid",
         "probe_moment": "probe: moment in the left shear field", "probe_moment_per_force": "probe: moment per force",
         "probe_print_shift": "probe: left print's shift since the capture"}
SEES = {"hold_force": "force reading", "pad_force": "force reading (F)", "lever_arm": "vision, depth",
        "print_area": "touch", "area_beyond_force": "touch", "visible_lever": "overhead depth (planning)",
        "probe_moment": "touch at the probe (S)", "probe_moment_per_force": "touch + force at the probe (S+F)",
        "probe_print_shift": "touch at the probe and before"}


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate ``v`` [3] by the unit quaternion ``q`` (w, x, y, z)."""
    w, u = q[0], q[1:]
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def lever_arm(grasp: np.ndarray, pose: np.ndarray, com_local: np.ndarray) -> float:
    """Horizontal distance (m) from the centre of mass to the closing line through the grasp centre."""
    com = pose[:3] + quat_rotate(pose[3:] / np.linalg.norm(pose[3:]), com_local)
    d = com[:2] - grasp[:2]
    closing = np.array([math.cos(grasp[3]), math.sin(grasp[3])])
    return float(abs(d[0] * closing[1] - d[1] * closing[0]))


LABEL_KEYS = keys.LABEL_KEYS
NEED_KEY = keys.NEED_FORCE


def _optional(reader: ShardReader, row, key: str) -> bool:
    """Whether the shards hold ``key`` (older datasets lack the newer columns)."""
    try:
        reader.read(row["shard"], int(row["row"]), [key])
        return True
    except KeyError:
        return False


def _centroid(d: np.ndarray, px: float) -> np.ndarray:
    """(x, y) m of a deformation map's pressure centroid (pixels from the top-left; NaN when nothing is pressed)."""
    w = np.clip(d, 0.0, None)
    total = w.sum()
    if total <= 0:
        return np.full(2, np.nan)
    rows, cols = np.indices(w.shape)
    return np.array([(w * cols).sum(), (w * rows).sum()]) / total * px


def field_moment(shear: np.ndarray, d: np.ndarray, cfg: TactileSensorConfig) -> float:
    """N m: the moment about the print's pressure centroid of the traction ``G / t * u`` a shear field ``u``
    [H, W, 2] (x columns, y rows) implies, the inverse of `tactile.model.shear_field`'s torsion."""
    c = _centroid(d, cfg.pixel_size)
    if not np.isfinite(c).all():
        return 0.0
    rows, cols = np.indices(d.shape)
    rx, ry = cols * cfg.pixel_size - c[0], rows * cfg.pixel_size - c[1]
    tau = shear.astype(np.float64) * cfg.shear_modulus / cfg.gel_thickness
    return float(((rx * tau[..., 1] - ry * tau[..., 0]) * cfg.pixel_size**2).sum())


def sample_features(root: Path, split: str, label: str = "lift") -> dict[str, np.ndarray]:
    """Per sample: the quantities of `MEASURED` (+ ``visible_lever`` and ``need_force`` where the shards hold
    them), ``label`` (the lift label, or with ``label="stable"`` the pose-stable one) and ``object_id``."""
    if label not in LABEL_KEYS:
        raise ValueError(f"label={label!r}: expected one of {sorted(LABEL_KEYS)}")
    label_key = LABEL_KEYS[label]
    index = read_index(root)
    if split != "all":
        index = index[index["split"] == split]
    if index.empty:
        raise SystemExit(f"{root}: no {split} samples in index.csv")
    cfg, px = EpisodeConfig(), TactileSensorConfig().pixel_size
    reader = ShardReader(root)
    names = (keys.GRASP, keys.OBJECT_POSE, keys.HOLD_FORCE, keys.PAD_FORCE, keys.TACTILE_LEFT_DEFORMATION,
             keys.MESH_SOURCE)
    com_cache: dict[tuple, np.ndarray] = {}
    out = {k: [] for k in (*MEASURED, "label", "object_id")}
    first = index.iloc[0]
    optional = [(name, key) for name, key in (("visible_lever", keys.GRASP_LEVER), ("need_force", NEED_KEY))
                if _optional(reader, first, key)]  # collected by code that records them
    from_shard = label_key not in index.columns
    if from_shard and not _optional(reader, first, label_key):
        raise SystemExit(f"{root}: no {label_key!r} in the shards or index.csv (label={label}): collected before the "
                         "pose-stable label existed?")
    probe = _optional(reader, first, keys.PROBE_TACTILE_LEFT_SHEAR)
    probe_names = (keys.PROBE_TACTILE_LEFT_SHEAR, keys.PROBE_TACTILE_LEFT_DEFORMATION, keys.PROBE_PAD_FORCE)
    names += tuple(key for _, key in optional) + ((label_key,) if from_shard else ())
    for name, _ in optional:
        out[name] = []
    for name in PROBE_FEATURES if probe else ():
        out[name] = []
    sensor = TactileSensorConfig()
    try:
        for row in tqdm(index.itertuples(), total=len(index), desc="samples", unit="smp"):
            grasp, pose, hold, pad, deform, source, *extra = reader.read(row.shard, int(row.row), names)
            if probe:
                shear, probe_deform, probe_pad = reader.read(row.shard, int(row.row), probe_names)
                moment = abs(field_moment(shear, probe_deform, sensor))
                out["probe_moment"].append(moment * 1000)
                out["probe_moment_per_force"].append(moment / max(float(np.min(probe_pad)), 1e-3) * 1000)
                shift = _centroid(probe_deform, px) - _centroid(deform, px)
                lost = np.hypot(*probe_deform.shape) * px  # no print left at the probe: the gel's diagonal
                out["probe_print_shift"].append(float(np.linalg.norm(shift) if np.isfinite(shift).all() else lost)
                                                * 1000)
            for (name, _), v in zip(optional, extra, strict=False):
                out[name].append(float(v) * (1000 if name == "visible_lever" else 1))
            source = source.decode() if isinstance(source, bytes) else str(source)
            key = (row.object_id, float(row.scale), source)
            if key not in com_cache:
                src = "proxy" if source == "proxy" else "auto"
                com_cache[key] = prepare_object(row.object_id, src).mass.scaled(float(row.scale)).com
            out["hold_force"].append(float(hold))
            out["pad_force"].append(float(np.min(pad)))
            out["lever_arm"].append(lever_arm(grasp, pose, com_cache[key]) * 1000)
            out["print_area"].append(float((deform > cfg.deform_threshold).sum()) * (px * 1000) ** 2)
            out["label"].append(int(extra[-1]) if from_shard else int(getattr(row, label_key)))
            out["object_id"].append(row.object_id)
    finally:
        reader.close()
    f = {k: np.asarray(v) for k, v in out.items()}
    f["area_beyond_force"] = np.zeros(len(f["label"]))
    for obj in set(f["object_id"]):
        m = f["object_id"] == obj
        x, y = np.log(np.maximum(f["pad_force"][m], 1e-3)), np.log(np.maximum(f["print_area"][m], 1e-3))
        slope, icpt = np.polyfit(x, y, 1) if np.ptp(x) > 0 else (0.0, y.mean())
        f["area_beyond_force"][m] = y - (slope * x + icpt)
    return f


def lever_rule_rows(f: dict[str, np.ndarray], n_folds: int = 3) -> list[str]:
    """The per-object force rule on ln(commanded force), without and with its term for the visible lever, fitted on
    each of the trainer's folds' training rows: within-object AUROC (mean over objects, interval resampling
    objects) and log loss of the test rows. What the lever adds to knowing the object and the force."""
    from lightning_module.baselines import fit_object_force_rule

    objects, label, force, lever = f["object_id"], f["label"], f["hold_force"], f["visible_lever"] / 1000
    prob = {"per-object force rule": np.zeros(len(label)), "... with the lever term": np.zeros(len(label))}
    tested = np.zeros(len(label), dtype=bool)
    for train, test in fold_splits(objects, label, n_folds=n_folds):
        for name, lv in zip(prob, (None, lever), strict=True):
            rule = fit_object_force_rule(objects[train], force[train], label[train],
                                         lever=None if lv is None else lv[train])
            prob[name][test] = rule.probability(objects[test], force[test], None if lv is None else lv[test])
        tested[test] = True
    rows = []
    for name, p in prob.items():
        per_obj = within_object_aurocs(p[tested], label[tested], objects[tested])
        mean, lo, hi = object_bootstrap({o: [a] for o, a in per_obj.items()})
        q = np.clip(p[tested], 1e-9, 1 - 1e-9)
        loss = -np.mean(label[tested] * np.log(q) + (1 - label[tested]) * np.log(1 - q))
        rows.append(f"| {name} | {mean:.3f} | [{lo:.3f}, {hi:.3f}] | {loss:.3f} |")
    return ["", f"The per-object force rule on the same {n_folds} folds, without and with the visible lever "
            "(test rows):", "", "| rule | within-object AUROC | 95 % interval | log loss |", "|---|---|---|---|",
            *rows]


def physics_rule(f: dict[str, np.ndarray], n_folds: int = 3) -> list[str]:
    """Coulomb's law as a one-parameter baseline on the trainer's folds: two pads of friction mu hold an object of
    mass m when 2 mu F >= m g, i.e. F / m >= c; c is fitted on each fold's training rows. Beside it the report's
    per-object majority (`baselines.predict_object_majority`) on the same rows, and one force threshold per object
    (fitted on that object's training rows): what a model that knows the object and reads the force can reach when
    nothing but the force decides."""
    mass = np.array([get_spec(o).mass_kg for o in f["object_id"]])
    ratio, label, objects = f["pad_force"] / mass, f["label"], f["object_id"]
    correct, majority, tested, cs = np.zeros(len(ratio)), np.zeros(len(ratio)), np.zeros(len(ratio), dtype=bool), []
    per_object = np.zeros(len(ratio))
    for train, test in fold_splits(objects, label, n_folds=n_folds):
        rule = fit_coulomb_rule(f["pad_force"][train], mass[train], label[train])  # the report's Coulomb rule
        cs.append(rule.c)
        correct[test] = rule.predict(f["pad_force"][test], mass[test]) == label[test]
        threshold = fit_object_threshold_rule(objects[train], f["pad_force"][train], label[train])
        per_object[test] = threshold.predict(objects[test], f["pad_force"][test]) == label[test]
        tr_obj, tr_label = objects[train], label[train]
        counts = {o: (int((tr_label[tr_obj == o] == 0).sum()), int(tr_label[tr_obj == o].sum())) for o in set(tr_obj)}
        majority[test] = predict_object_majority(counts, objects[test]) == label[test]
        tested[test] = True
    rows = []
    for name, v in (("force / mass rule", correct), ("per-object force threshold", per_object),
                    ("per-object majority", majority)):
        mean, lo, hi = object_bootstrap({o: v[tested & (objects == o)] for o in sorted(set(objects))})
        rows.append(f"| {name} | {100 * mean:.1f} | [{100 * lo:.1f}, {100 * hi:.1f}] |")
    mu = GRAVITY / (2 * np.mean(cs))
    return ["", f"A physics baseline on the trainer's {n_folds} folds (`folds.fold_splits`, 20 % test, stratified by "
            f"object and label): success iff the weaker pad's force >= c x the catalog mass, c fitted on each fold's "
            f"training rows (c = {', '.join(f'{c:.2f}' for c in cs)} N/kg, i.e. an effective friction "
            f"mu = g / 2c = {mu:.2f}). Test accuracy over the folds' test rows, 95 % interval resampling whole "
            "objects:", "", "| rule | test acc % | 95 % interval |", "|---|---|---|", *rows]


def bin_rows(f: dict[str, np.ndarray], low: float = 0.2, high: float = 0.8, min_rows: int = 5) -> list[str]:
    """Within-(object, force-bin) AUROCs of each quantity but the commanded force, and the objects with a bin that
    holds both outcomes (success share in [low, high], >= ``min_rows`` rows): with the object and the force held
    nearly fixed, what is left to decide the grasp, and which sensor sees it."""
    need = f.get("need_force")
    usable = need is not None and np.isfinite(need).all() and (need > 0).all()
    bins = force_bins(f["object_id"], f["hold_force"], need if usable else None)
    if usable:
        edges = ", ".join(f"{m:g}" for m in NEED_MULTIPLES)
        how = f"the hold force in multiples of the force a centred grasp needs (`{NEED_KEY}`; edges {edges} x)"
    else:
        how = "the object's quartiles of the hold force (the dataset has no need force)"
    mixed = mixed_bins(f["label"], f["object_id"], bins, low, high, min_rows)
    objects = sorted(set(f["object_id"]))
    lines = ["", f"Within (object, force bin): bins of {how}. Objects with both outcomes inside one bin "
             f"({100 * low:.0f}-{100 * high:.0f} % success, >= {min_rows} rows): **{len(mixed)} of {len(objects)}**"
             + (f" ({', '.join(mixed)})" if mixed else "") + ". AUROC of each quantity within a cell, mean over the "
             "cells with both classes, 95 % interval resampling whole objects:", "",
             "| quantity | seen by | cells | objects | mean AUROC | 95 % interval |", "|---|---|---|---|---|---|"]
    features = [k for k in (*FEATURES, "visible_lever", *PROBE_FEATURES) if k in f and k != "hold_force"]
    for feat in features:
        cells = within_bin_aurocs(f[feat], f["label"], f["object_id"], bins)
        per_obj: dict[str, list[float]] = {}
        for (o, _), a in cells.items():
            per_obj.setdefault(o, []).append(a)
        mean, lo, hi = object_bootstrap(per_obj)
        lines.append(f"| {NAMES[feat]} ({UNITS[feat]}) | {SEES[feat]} | {len(cells)} | {len(per_obj)} | {mean:.2f} | "
                     f"[{lo:.2f}, {hi:.2f}] |")
    return lines


def report(f: dict[str, np.ndarray], root: Path, split: str, label: str = "lift") -> str:
    objects = sorted(set(f["object_id"]))
    lines = [f"# What decides a grasp within an object: {root} ({split}, {len(f['label'])} samples, "
             f"{len(objects)} objects{', pose-stable label' if label == 'stable' else ''})", "",
             "Within-object AUROC of each quantity for the outcome (0.5 = no information; < 0.5: more of it "
             "predicts a drop); mean over objects with both classes, 95 % interval resampling whole objects.", "",
             "| quantity | seen by | objects | mean AUROC | 95 % interval | median (all samples) |",
             "|---|---|---|---|---|---|"]
    per_feature = {}
    features = [k for k in (*FEATURES, "visible_lever", *PROBE_FEATURES) if k in f]
    for feat in features:
        per_obj = {}
        for obj in objects:
            m = f["object_id"] == obj
            a = auroc(f[feat][m], f["label"][m])
            if a is not None:
                per_obj[obj] = [a]
        per_feature[feat] = per_obj
        mean, lo, hi = object_bootstrap(per_obj)
        lines.append(f"| {NAMES[feat]} ({UNITS[feat]}) | {SEES[feat]} | {len(per_obj)} | {mean:.2f} | "
                     f"[{lo:.2f}, {hi:.2f}] | {np.median(f[feat]):.1f} |")
    lines += ["", "Per object (AUROC; success share; median lever arm mm and print area mm²):", "",
              "| object | mass kg | n | success | " + " | ".join(NAMES[k] for k in FEATURES) + " | lever mm | print mm² |",
              "|---|---|---|---|" + "---|" * len(FEATURES) + "---|---|"]
    for obj in objects:
        m = f["object_id"] == obj
        cells = [f"{per_feature[k][obj][0]:.2f}" if obj in per_feature[k] else "–" for k in FEATURES]
        lines.append(f"| {obj} | {get_spec(obj).mass_kg:.3f} | {int(m.sum())} | {f['label'][m].mean() * 100:.0f} % | "
                     + " | ".join(cells) + f" | {np.median(f['lever_arm'][m]):.1f} | {np.median(f['print_area'][m]):.1f} |")
    # success by within-object tertile of the lever arm: the torque effect with the object held fixed
    lines += ["", "Success by the lever arm's tertile within each object (pooled over objects):", "",
              "| tertile | samples | success |", "|---|---|---|"]
    tert = np.full(len(f["label"]), -1)
    for obj in objects:
        m = np.flatnonzero(f["object_id"] == obj)
        ranks = np.argsort(np.argsort(f["lever_arm"][m], kind="stable"), kind="stable")
        tert[m] = (3 * ranks) // len(m)
    for t, name in enumerate(("smallest third", "middle third", "largest third")):
        sel = tert == t
        lines.append(f"| {name} | {int(sel.sum())} | {f['label'][sel].mean() * 100:.1f} % |")
    lines += bin_rows(f)
    lines += physics_rule(f)
    if "visible_lever" in f:
        lines += lever_rule_rows(f)
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lightning_module.studies.grip_causes",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset", type=Path, help="a recorded grasp dataset folder (index.csv and shards)")
    ap.add_argument("--out", type=Path, default=None, help="also write the tables here (markdown)")
    ap.add_argument("--split", choices=("known", "unknown", "all"), default="all",
                    help="the samples of the known objects, of the unknown ones, or all (default)")
    ap.add_argument("--label", choices=sorted(LABEL_KEYS), default="lift",
                    help="the outcome studied: the lift label (default, the paper's) or the pose-stable one")
    args = ap.parse_args(argv)
    text = report(sample_features(args.dataset, args.split, args.label), args.dataset, args.split, args.label)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        print(f"[grip-causes] wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
