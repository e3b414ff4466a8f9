"""A study page's headline tables, in markdown, from the artefacts committed beside it.

    python -m lightning_module.studies.tables docs/results/grip-study
    python -m lightning_module.studies.tables docs/results/grasp-selection

The folder's name picks the study: ``grip-study`` (Table I, Table III, accuracy vs N and the regularised recipe, from
its CSVs), ``stability-study`` (Table I: each set beside the best rule with the same information), ``grasp-selection`` (every arm on the same scenes, the force table's two tests and the headroom ceiling,
recomputed from the runs' ``runs/*.json.gz`` by the studies that made them), ``demo`` and ``real-scans`` (their summary CSVs). Each table is printed as it stands on the study's
``README.md``; ``tests/test_study_tables.py`` checks that it does, so a page cannot drift from its artefacts.
"""

from __future__ import annotations

import argparse
import contextlib
import io
from pathlib import Path

import pandas as pd

from lightning_module.report import fmt_ci, fmt_pct, fmt_pp, missing

SELECTION_SEEDS = (27, 28, 29, 30)  # the every-arm table: the second force-table test's scenes
FORCE_TABLE_TESTS = {"seeds 23–26": (23, 24, 25, 26), "seeds 27–30": (27, 28, 29, 30)}
TOUCH_GATE = 1.3  # chosen on the calibration runs' squeeze-test captures, before either test was read
STRONGEST_N = 8.0


def _auroc(v) -> str:
    return "" if missing(v) else f"{v:.2f}"


def md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _csv(folder: Path, name: str) -> pd.DataFrame:
    path = folder / name
    if not path.is_file():
        raise SystemExit(f"{path}: missing (the study's committed table; see {folder / 'README.md'})")
    return pd.read_csv(path)


# ---- grip study ------------------------------------------------------------------------------------------------

def grip_study(folder: Path) -> dict[str, str]:
    t1, t3, bl = _csv(folder, "table1.csv"), _csv(folder, "table3.csv"), _csv(folder, "baselines.csv")
    physics, reg, curve = _csv(folder, "physics_rules.csv"), _csv(folder, "regularised.csv"), _csv(folder, "accuracy_vs_n.csv")
    known, unknown = bl[bl["split"] == "known"], bl[bl["split"] == "unknown"]

    def baseline_label(r) -> str:  # the mass rule names its fitted threshold, the same on every fold
        fitted = r["fitted"] if isinstance(r["fitted"], str) else ""
        return f"*{r['label']}*" + (f" ({fitted.removeprefix('every fold: ')})" if fitted.startswith("every fold") else "")

    rows = [[r["label"], fmt_pct(r["acc_mean"], r["acc_std"]), fmt_ci(r["ci_lo"], r["ci_hi"]),
             fmt_pp(r["minus_object_majority"], r["minus_object_majority_lo"], r["minus_object_majority_hi"]),
             _auroc(r["within_auroc"])] for _, r in t1.iterrows()]
    rows += [[baseline_label(r), fmt_pct(r["acc_mean"], r["acc_std"]), fmt_ci(r["ci_lo"], r["ci_hi"]), "", "0.5"]
             for _, r in known.iterrows()]
    rows += [[f"*{r['label']}*", fmt_pct(r["acc"]), fmt_ci(r["ci_lo"], r["ci_hi"]), "", ""] for _, r in physics.iterrows()]
    table1 = md_table(["set", "ours (3 folds)", "95 % CI (objects)", "− per-object majority (pp) [95 % CI]",
                       "within-object AUROC"], rows)

    rows = [[r["label"], fmt_pct(r["acc_mean"], r["acc_std"]), fmt_ci(r["ci_lo"], r["ci_hi"]),
             fmt_pp(r["minus_always_majority"], r["minus_always_majority_lo"], r["minus_always_majority_hi"]),
             _auroc(r["within_auroc"])] for _, r in t3.iterrows()]
    rows += [[baseline_label(r), fmt_pct(r["acc_mean"], r["acc_std"]), fmt_ci(r["ci_lo"], r["ci_hi"]), "", "0.5"]
             for _, r in unknown.iterrows()]
    table3 = md_table(["set", "ours (3 folds)", "95 % CI (objects)", "− always-majority (pp) [95 % CI]",
                       "within-object AUROC"], rows)

    labels = dict(zip(t1["modality"], t1["label"], strict=True))
    sizes = sorted(curve["n_samples"].unique())
    by = curve.set_index(["modality", "n_samples"])["acc_mean"]
    rows = [[labels[m]] + [fmt_pct(by.get((m, n), float("nan"))) for n in sizes] for m in t1["modality"]]
    vs_n = md_table(["set"] + [f"N = {n}" for n in sizes], rows)

    rows = [[r["label"], f"{fmt_pct(r['acc_mean'], r['acc_std'])} [{fmt_ci(r['ci_lo'], r['ci_hi'], ', ')}]",
             fmt_pp(r["minus_object_majority"], r["minus_object_majority_lo"], r["minus_object_majority_hi"]),
             _auroc(r["within_auroc"]), fmt_pct(r["unknown_acc"]),
             fmt_pp(r["minus_always_majority"], r["minus_always_majority_lo"], r["minus_always_majority_hi"])]
            for _, r in reg.iterrows()]
    regularised = md_table(["set (N = 990)", "known [95 % CI, objects]", "− per-object majority (55.1)",
                            "within-object AUROC", "unknown", "− always-majority (50.4)"], rows)
    return {"Table I": table1, "Table III": table3, "accuracy vs N": vs_n, "regularised recipe": regularised}


# ---- stability study -------------------------------------------------------------------------------------------

STABILITY_RULES = {"object_majority": "per-object majority", "coulomb": "Coulomb rule (weaker pad ≥ c × mass)",
                   "force_threshold": "per-object force threshold",
                   "lever_rule": "lever rule (object + force + visible lever)"}


def stability_study(folder: Path) -> dict[str, str]:
    """Table I of the stability study: each learned set beside the best rule with the same information, then the
    rules (``table1.csv`` and ``baselines.csv`` as the report wrote them)."""
    t1, bl = _csv(folder, "table1.csv"), _csv(folder, "baselines.csv")
    known = bl[(bl["split"] == "known") & bl["rule"].isin(STABILITY_RULES)].set_index("rule")
    rows = [[r["label"], fmt_pct(r["acc_mean"], r["acc_std"]), fmt_ci(r["ci_lo"], r["ci_hi"]),
             f"{STABILITY_RULES[r['rival']].split(' (')[0]} {fmt_pct(r['rival_acc'])}",
             fmt_pp(r["minus_rival"], r["minus_rival_lo"], r["minus_rival_hi"]), _auroc(r["within_bin_auroc"])]
            for _, r in t1.iterrows()]
    rows += [[f"*{label}*", fmt_pct(known.at[rule, "acc_mean"], known.at[rule, "acc_std"]),
              fmt_ci(known.at[rule, "ci_lo"], known.at[rule, "ci_hi"]), "", "", ""]
             for rule, label in STABILITY_RULES.items()]
    return {"Table I": md_table(["set", "ours", "95 % CI (objects)", "best rule, same information",
                                 "− it (pp) [95 % CI]", "within-(object, force-bin) AUROC"], rows)}


# ---- grasp selection -------------------------------------------------------------------------------------------

def _runs(folder: Path, kind: str, seeds) -> list[Path]:
    paths = [folder / "runs" / f"{kind}_seed{s}.json.gz" for s in seeds]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise SystemExit(f"missing run(s) {missing} (the study's committed runs; see {folder / 'README.md'})")
    return paths


def every_arm(folder: Path) -> tuple[dict, str]:
    """The selection_table study's table over SELECTION_SEEDS: (its {split: rows}, markdown of the known split and the
    unknown split one after the other)."""
    from lightning_module.studies import selection_table as st

    dep = _runs(folder, "deployable", SELECTION_SEEDS)
    with contextlib.redirect_stdout(io.StringIO()):  # st.load names each run it reads; the page names them itself
        sources = {name: (p, st.load(p, protocol)) for name, p, protocol in
                   (("restore", _runs(folder, "restore", SELECTION_SEEDS), "restore"),
                    ("clean", _runs(folder, "analytic", SELECTION_SEEDS), "deployable"))}
        tab = st.table(st.load(dep, "deployable"), sources)
    out = []
    for split, rows in tab.items():
        body = [[r["row"], f"{100 * r['success'][0]:.1f} % [{100 * r['success'][1]:.1f}, {100 * r['success'][2]:.1f}]",
                 "–" if r["force"] is None else f"{r['force']:.2f} N",
                 "" if r["row"] == "predictor" else fmt_pp(*r["predictor_gain"]) + " pp"] for r in rows]
        out.append(f"{split} objects, {rows[0]['episodes']} episodes:\n\n"
                   + md_table(["arm", "lift success [95 % CI]", "mean force", "predictor minus it [95 % CI]"], body))
    return tab, "\n\n".join(out)


def force_table_tests(folder: Path) -> str:
    """The force table fitted on the 14 calibration runs, replayed closing straight (with and without the touch gate)
    on each fresh test and on both pooled, against the strongest fixed force on the same episodes."""
    from lightning_module.predictor import force_rule
    from lightning_module.studies import gentle_offline as go
    from maniskill_tactile.grasp_selection.results import read_result

    calibration = sorted((folder / "runs").glob("calibration_seed*.json.gz"))
    if len(calibration) != 14:
        raise SystemExit(f"{folder / 'runs'}: {len(calibration)} calibration_seed*.json.gz, expected the 14 "
                         "force_rule.direct_levels=true runs the force table is fitted on")
    rule = force_rule("force_table", [str(p) for p in calibration])
    tests = {**FORCE_TABLE_TESTS, "both pooled": tuple(s for v in FORCE_TABLE_TESTS.values() for s in v)}
    rows = []
    for name, seeds in tests.items():
        result = go.pooled([read_result(p) for p in _runs(folder, "deployable", seeds)])
        r = go.replay_deployable(result, taus=(0.9,), rules={"force_table": rule}, touch_gate=TOUCH_GATE)["known"]
        for arm in (f"force_table, direct close, touch gate {TOUCH_GATE:g}", "force_table, direct close"):
            success, force, gain, lo, hi = r["rules"][arm][0.9]
            rows.append([name, str(r["episodes"]), fmt_pct(r["strongest"]),
                         "closing straight" + (f", touch gate {TOUCH_GATE:g}" if "gate" in arm else ""),
                         fmt_pct(success), f"{force:.2f} N", fmt_pp(gain, lo, hi), f"{100 * (1 - force / STRONGEST_N):.1f} %"])
    return md_table(["test", "known episodes", "strongest fixed (8 N)", "force table", "success", "mean force",
                     "vs strongest fixed (pp) [95 % CI]", "force saved"], rows)


def headroom(folder: Path) -> str:
    from lightning_module.studies.selection_headroom import headroom as room
    from maniskill_tactile.grasp_selection.results import read_result

    rows = []
    for seeds, ks in (((1, 2), (4, 8)), (SELECTION_SEEDS, (4,))):
        kind = "restore_k8" if seeds == (1, 2) else "restore"
        for path, s in zip(_runs(folder, kind, seeds), seeds, strict=True):
            for k, r in room(read_result(path), ks)["known"].items():
                rows.append([str(s), str(k), fmt_pct(r["first_valid"]), fmt_pct(r["oracle"]),
                             fmt_pp(r["oracle"] - r["first_valid"]) + " pp", fmt_pct(r["oracle_valid"])])
    return md_table(["seed", "K", "first valid", "oracle", "headroom over first valid", "oracle among touch-valid"],
                    rows)


def grasp_selection(folder: Path) -> dict[str, str]:
    return {"every arm": every_arm(folder)[1], "force table": force_table_tests(folder), "headroom": headroom(folder)}


# ---- demo, real scans ------------------------------------------------------------------------------------------

def demo(folder: Path) -> dict[str, str]:
    if (folder / "baselines.csv").exists():  # a report since 0.4.0: every set beside its best rule, as the studies
        return stability_study(folder)
    t = _csv(folder, "table1.csv")
    rows = [[r["label"] if r["modality"] != "object_majority" else f"*{r['label']}*", fmt_pct(r["acc_mean"], r["acc_std"]),
             fmt_pp(r["minus_object_majority"], r["minus_object_majority_lo"], r["minus_object_majority_hi"]),
             _auroc(r["within_auroc"])] for _, r in t.iterrows()]
    return {"Table I": md_table(["set", "accuracy (3 folds)", "− per-object majority (pp) [95 % CI]",
                                 "within-object AUROC"], rows)}


def real_scans(folder: Path) -> dict[str, str]:
    t = _csv(folder, "check_48.csv")
    rows = [[r["object"], f"{r['kept']}/{r['attempts']}", str(r["no_tactile_signal"]), r["rejections"]]
            for _, r in t.iterrows()]
    kept, n, nts = t["kept"].sum(), t["attempts"].sum(), t["no_tactile_signal"].sum()
    rows.append([f"**{len(t)} scans**", f"**{kept}/{n} ({100 * kept / n:.0f} %)**", f"{nts} ({100 * nts / n:.1f} %)", ""])
    return {"check": md_table(["scan", "kept", "no_tactile_signal", "rejections"], rows)}


STUDIES = {"grip-study": grip_study, "stability-study": stability_study, "probe-study": stability_study,
           "grasp-selection": grasp_selection, "demo": demo, "real-scans": real_scans}


def tables(folder: Path) -> dict[str, str]:
    """{table name: markdown} of the study in `folder` (named as in STUDIES)."""
    study = STUDIES.get(folder.name)
    if study is None:
        raise SystemExit(f"{folder}: not a study folder; expected one of {sorted(STUDIES)} under docs/results/")
    return study(folder)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lightning_module.studies.tables", description=__doc__.split("\n\n")[0])
    ap.add_argument("study", type=Path, help=f"a study folder: docs/results/{{{','.join(STUDIES)}}}")
    args = ap.parse_args(argv)
    for name, md in tables(args.study).items():
        print(f"<!-- {name} -->\n{md}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
