"""scripts/selection_headroom.py: what choosing among the first K candidates could gain over first valid."""

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "selection_headroom.py"
spec = importlib.util.spec_from_file_location("selection_headroom", SCRIPT)
sh = importlib.util.module_from_spec(spec)
spec.loader.exec_module(sh)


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
