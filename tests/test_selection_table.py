"""lightning_module.studies.selection_table: one table per split from a deployable run, its restore twin and the clean planner's."""

import gzip
import json

import pytest

from lightning_module.studies import selection_table as st

ARMS = ("first_choice", "strongest_fixed", "first_valid", "predictor")


def _run(path, protocol, per_object, seed=27):
    """A result file: per_object = {object: [episode detail]}, all in the known split."""
    splits = {"known": {"per_object": {o: {"episodes_detail": eps} for o, eps in per_object.items()}}}
    path.write_text(json.dumps({"protocol": protocol, "seed": seed, "k": 2, "hold_forces": [2.0, 8.0],
                                "splits": splits, "config": {"planner": "grconvnet"}}))
    return path


def _deployed(seed, labels, forces=(3.0, 8.0, 8.0, 2.0)):
    return {"seed": seed, **{f"{a}_label": v for a, v in zip(ARMS, labels, strict=True)},
            **{f"{a}_force": f for a, f in zip(ARMS, forces, strict=True)}}


def _restored(seed, label):
    return {"seed": seed, "label": label, "hold_force": [2.0, 8.0, 2.0, 8.0]}  # 2 grasps x 2 levels


def test_rows_pair_episodes_across_runs_and_read_random_and_oracle_from_every_lifted_candidate(tmp_path):
    dep = _run(tmp_path / "d.json", "deployable", {"a": [_deployed(1, (0, 1, 1, 1)), _deployed(2, (0, 0, 1, 0))],
                                                   "b": [_deployed(3, (1, 1, 1, 1))]})
    # restore lists its episodes in another order: pairing is by (object, seed)
    res = _run(tmp_path / "r.json", "restore", {"a": [_restored(2, [0, 0, 0, 1]), _restored(1, [1, 0, 0, 0])],
                                                "b": [_restored(3, [1, 1, 1, 1])]})
    clean = _run(tmp_path / "c.json", "deployable", {"b": [_deployed(3, (0, 1, 1, 1))],
                                                     "a": [_deployed(1, (1, 1, 1, 1)), _deployed(2, (0, 1, 1, 1))]})
    tab = st.table(st.load([dep], "deployable"), {"restore": ([res], st.load([res], "restore")),
                                                  "clean": ([clean], st.load([clean], "deployable"))})
    rows = {r["row"]: r for r in tab["known"]}
    assert len(rows) == len(st.ROWS)
    assert rows["predictor"]["success"][0] == pytest.approx(2 / 3)
    assert rows["predictor"]["force"] == pytest.approx(2.0)
    # random: the mean over all four candidates (1/4, 1/4, 1); at 8 N the mean over the two grasps (0, 1/2, 1)
    assert rows["random candidate (K x L)"]["success"][0] == pytest.approx(0.5)
    assert rows["random candidate (K x L)"]["force"] == pytest.approx(5.0)
    assert rows["random grasp at the strongest level"]["success"][0] == pytest.approx(0.5)
    assert rows["oracle (some candidate holds)"]["success"][0] == 1.0
    assert rows["oracle at the strongest level"]["success"][0] == pytest.approx(2 / 3)
    # the clean planner's own first choice: its episode 3 dropped, episodes 1-2 held at the drawn force
    first = rows["clean analytic planner (episode's own force)"]
    assert first["success"][0] == pytest.approx(1 / 3) and first["predictor_gain"][0] == pytest.approx(1 / 3)
    assert rows["clean analytic planner at the strongest level"]["predictor_gain"][0] == pytest.approx(-1 / 3)
    assert rows["first valid (touch rule, strongest level)"]["predictor_gain"][0] == pytest.approx(-1 / 3)
    assert rows["predictor over the clean planner's candidates"]["success"][0] == 1.0


def test_without_the_other_runs_only_the_deployable_rows_are_shown(tmp_path):
    dep = _run(tmp_path / "d.json", "deployable", {"a": [_deployed(1, (0, 1, 1, 1))]})
    rows = [r["row"] for r in st.table(st.load([dep], "deployable"), {})["known"]]
    assert rows == [name for name, source, _ in st.ROWS if source == "deployable"]


def test_a_run_of_other_scenes_or_protocol_is_named(tmp_path):
    dep = _run(tmp_path / "d.json", "deployable", {"a": [_deployed(1, (0, 1, 1, 1))]})
    other = _run(tmp_path / "r.json", "restore", {"a": [_restored(9, [0, 1, 0, 0])]}, seed=28)
    with pytest.raises(SystemExit, match="r.json: lacks 1 of"):
        st.table(st.load([dep], "deployable"), {"restore": ([other], st.load([other], "restore"))})
    # pooled runs that together lack an episode are all named, not only the first
    more = _run(tmp_path / "r2.json", "restore", {"a": [_restored(8, [0, 1, 0, 0])]}, seed=29)
    with pytest.raises(SystemExit, match="r.json, .*r2.json: lacks 1 of"):
        st.table(st.load([dep], "deployable"), {"restore": ([other, more], st.load([other, more], "restore"))})
    with pytest.raises(SystemExit, match="r.json: protocol='restore', expected 'deployable'"):
        st.load([other], "deployable")
    with pytest.raises(SystemExit, match="repeat another"):
        st.load([dep, dep], "deployable")


def test_the_command_line_prints_and_writes_the_table(tmp_path, capsys):
    dep = _run(tmp_path / "d.json", "deployable", {"a": [_deployed(1, (0, 1, 1, 1))]})
    assert st.main(["--deployable", str(dep), "--json", str(tmp_path / "t.json")]) == 0
    out = capsys.readouterr().out
    assert "known (1 episodes" in out and "predictor" in out
    assert json.loads((tmp_path / "t.json").read_text())["known"][-1]["row"] == "predictor"


def test_gzip_compressed_runs_give_the_same_table(tmp_path, capsys):
    dep = _run(tmp_path / "d.json", "deployable", {"a": [_deployed(1, (0, 1, 1, 1))], "b": [_deployed(2, (1, 0, 1, 1))]})
    res = _run(tmp_path / "r.json", "restore", {"a": [_restored(1, [1, 0, 0, 0])], "b": [_restored(2, [0, 1, 0, 1])]})
    for path in (dep, res):
        with gzip.open(path.with_name(path.name + ".gz"), "wt") as f:
            f.write(path.read_text())
    tables = []
    for suffix in (".json", ".json.gz"):
        assert st.main(["--deployable", str(tmp_path / f"d{suffix}"), "--restore", str(tmp_path / f"r{suffix}"),
                        "--json", str(tmp_path / f"t{suffix}.out")]) == 0
        tables.append((tmp_path / f"t{suffix}.out").read_text())
        assert "random candidate (K x L)" in capsys.readouterr().out
    assert tables[0] == tables[1]


def test_help_says_what_the_study_answers(capsys):
    with pytest.raises(SystemExit) as exit_:
        st.main(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert exit_.value.code == 0 and "compare with the cheap arms" in out and "--restore" in out
