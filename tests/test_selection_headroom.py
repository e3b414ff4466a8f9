"""lightning_module.studies.selection_headroom: what choosing among the first K candidates could gain over first valid."""

import gzip
import json

import pytest

from lightning_module.studies import selection_headroom as sh


def _result(episodes, hold_forces=None):
    return {"hold_forces": hold_forces, "splits": {"known": {"per_object": {"a": {"episodes_detail": episodes}}}}}


def test_headroom_counts_the_first_k_candidates_only():
    eps = [{"label": [0, 1, 1], "valid": [False, True, True]},  # first valid (grasp 1) holds
           {"label": [0, 0, 1], "valid": [True, True, True]},  # first valid drops, grasp 2 holds
           {"label": [1, 0, 0], "valid": [False, False, False]}]  # none valid: first valid is grasp 0, it holds
    r = sh.headroom(_result(eps), ks=(1, 3))["known"]
    assert r[1] == {"episodes": 3, "first_choice": pytest.approx(1 / 3), "first_valid": pytest.approx(1 / 3),
                    "oracle": pytest.approx(1 / 3), "oracle_valid": 0.0}
    assert r[3]["first_valid"] == pytest.approx(2 / 3) and r[3]["oracle"] == 1.0
    assert r[3]["oracle_valid"] == pytest.approx(2 / 3)  # the third episode holds only with an invalid grasp
    with pytest.raises(ValueError, match="K = 4"):
        sh.headroom(_result(eps), ks=(4,))


def test_with_force_levels_one_level_is_read():
    # 2 grasps x levels (2, 8) N: grasp 0 holds only at 8 N, grasp 1 at both
    eps = [{"label": [0, 1, 1, 1], "valid": [True] * 4}]
    top = sh.headroom(_result(eps, [2.0, 8.0]), ks=(2,))["known"][2]
    low = sh.headroom(_result(eps, [2.0, 8.0]), ks=(2,), level=0)["known"][2]
    assert (top["first_valid"], top["oracle"]) == (1.0, 1.0) and (low["first_valid"], low["oracle"]) == (0.0, 1.0)


def test_a_gzip_compressed_result_reads_as_the_plain_one(tmp_path, capsys):
    eps = [{"label": [0, 1, 1], "valid": [False, True, True]}, {"label": [0, 0, 1], "valid": [True, True, True]}]
    result = {"protocol": "restore", **_result(eps)}
    (tmp_path / "r.json").write_text(json.dumps(result))
    with gzip.open(tmp_path / "r.json.gz", "wt") as f:
        json.dump(result, f)
    printed = []
    for name in ("r.json", "r.json.gz"):
        assert sh.main([str(tmp_path / name), "--k", "1", "3"]) == 0
        printed.append(capsys.readouterr().out.replace(name, "RUN"))
    assert printed[0] == printed[1] and "K=3 (2 episodes): first choice 0.0, first valid 50.0" in printed[0]


def test_help_says_what_the_study_answers(capsys):
    with pytest.raises(SystemExit) as exit_:
        sh.main(["--help"])
    assert exit_.value.code == 0 and "could choosing among the detector's first K grasps gain" in " ".join(capsys.readouterr().out.split())
