"""The select_grasps CLI and its config: the force_rule group, the refused flat keys, typos, --help and --cfg job.

No simulation: the run itself is stubbed where a test needs its result file."""

import json
import subprocess
import sys
from dataclasses import fields
from types import SimpleNamespace

import pytest
import yaml

import lightning_module.select_grasps as sg
from maniskill_tactile.grasp_selection.config import (
    FORCE_RULES,
    ForceRuleConfig,
    SelectionConfig,
    field_docs,
    from_overrides,
    options,
)

USER_FIRST = ["checkpoint", "dataset", "k", "planner", "protocol", "episodes", "out"]


def test_the_force_rule_group_is_checked_on_construction():
    with pytest.raises(ValueError, match=r"force_rule.kind must be null or one of \['object_force'"):
        SelectionConfig(force_rule={"kind": "mass"}, dataset="d")
    with pytest.raises(ValueError, match="fitted on force_rule.source= or dataset=: give one of them"):
        SelectionConfig(force_rule={"kind": "object_force"}, checkpoint="x.ckpt")
    with pytest.raises(ValueError, match="is what a rule is fitted on: give force_rule.kind"):
        SelectionConfig(checkpoint="m.ckpt", force_rule={"source": "r/*.json"})
    with pytest.raises(ValueError, match="force_rule.source=RUN/grasp_selection_deployable.json"):
        SelectionConfig(force_rule={"kind": "force_table"}, dataset="d")
    with pytest.raises(ValueError, match=r"force_rule: .*'knd'.*\['kind', 'source', 'direct_levels'\]"):
        SelectionConfig(force_rule={"knd": "object_force"}, dataset="d")
    table = SelectionConfig(force_rule=ForceRuleConfig("force_table", "r/*.json"), dataset="d")
    assert table.force_rule.source == "r/*.json"
    # committed runs are gzip-compressed: a force table fits on them as well
    assert SelectionConfig(force_rule={"kind": "force_table", "source": "r/*.json.gz"}).baseline == "force_table"
    for bad in ({"protocol": "deployable"}, {"hold_forces": [1.0, 8.0]}):  # straight closes need both
        with pytest.raises(ValueError, match="force_rule.direct_levels .* needs protocol='deployable' and hold_forces"):
            SelectionConfig(force_rule={"direct_levels": True}, **bad)


@pytest.mark.parametrize("kind", FORCE_RULES[:2])
def test_the_rule_replaces_no_checkpoint_and_multiplies_one(kind):
    alone = SelectionConfig(force_rule={"kind": kind}, dataset="d")
    assert (alone.baseline, alone.prior) == (kind, None)
    times = SelectionConfig(force_rule={"kind": kind}, dataset="d", checkpoint="x.ckpt")
    assert (times.baseline, times.prior) == (None, kind)
    plain = SelectionConfig(checkpoint="x.ckpt")
    assert (plain.baseline, plain.prior) == (None, None)


@pytest.mark.parametrize("old,new", [("baseline=object_force", "force_rule.kind=object_force"),
                                     ("prior=object_lever", "force_rule.kind=object_lever"),
                                     ("rule_source=r/*.json", "force_rule.source=r/*.json"),
                                     ("direct_levels=true", "force_rule.direct_levels=true")])  # fmt: skip
def test_the_old_flat_keys_are_refused_naming_the_new_one(old, new):
    with pytest.raises(ValueError, match=rf"{old.split('=')[0]}= was replaced by .*give {new.replace('*', '[*]')}$"):
        from_overrides(["checkpoint=x.ckpt", "dataset=d", old])


def test_a_typo_names_the_field_and_what_it_expects():
    with pytest.raises(ValueError, match=r"episode=1: episode takes a dict, .*did you mean episodes=1\?"):
        from_overrides(["episode=1"])
    with pytest.raises(ValueError, match=r"unknown option 'episdoes'; did you mean episodes"):
        from_overrides(["episdoes=2"])
    with pytest.raises(ValueError, match=r"unknown option 'force_rule.knd'; did you mean force_rule.kind"):
        from_overrides(["force_rule.knd=object_force"])
    with pytest.raises(ValueError, match=r"k=abc: .*k expects int"):
        from_overrides(["k=abc"])
    with pytest.raises(ValueError, match="arguments are key=value"):
        from_overrides(["k"])
    # the CLI prints the message, not a traceback, and exits 2
    assert sg.main(["episode=1"]) == 2


def test_overrides_parse_as_the_scripts_write_them():
    cfg = from_overrides(["checkpoint=[a/model.ckpt,b/model.ckpt]", "dataset=DATA", "env.side_camera_size=112",
                          "first_choice_noise={}", "skip_reasons=[]", "hold_forces=[1,2,4,8]", "episode.hold_force=2",
                          "force_rule.kind=object_force", "progress=false"])  # fmt: skip
    assert cfg.checkpoint == ["a/model.ckpt", "b/model.ckpt"] and cfg.first_choice_noise == {}
    assert cfg.env == {"side_camera_size": 112, "tactile": {"backend": "raycast"}} and cfg.skip_reasons == []
    assert cfg.hold_forces == [1.0, 2.0, 4.0, 8.0] and cfg.episode == {"hold_force": 2}
    assert isinstance(cfg.force_rule, ForceRuleConfig) and cfg.prior == "object_force" and cfg.progress is False


def test_help_lists_the_users_options_first_with_defaults_and_descriptions(capsys):
    assert sg.main(["--help"]) == 0
    text = capsys.readouterr().out
    lines = [ln.strip() for ln in text.splitlines() if ln.startswith("  ") and "=" in ln.split()[0]]
    names = [ln.split("=")[0] for ln in lines]
    assert names[: len(USER_FIRST)] == USER_FIRST
    assert set(names) >= set(options()) and "force_rule.kind" in names and "baseline" not in names
    assert "checkpoint=null" in text and "k=8" in text and "force_rule.direct_levels=false" in text
    assert "env={side_camera_size: 224, tactile: {backend: raycast}}" in text
    # every option has a one-line description: on its own line, or the next one where the default is long
    for name, (cls, f) in options().items():
        assert field_docs(cls)[f.name].splitlines()[0] in text, name


def test_every_field_has_a_docstring():
    for cls in (SelectionConfig, ForceRuleConfig):
        assert set(field_docs(cls)) == {f.name for f in fields(cls)}, cls


def test_cfg_job_prints_the_config_and_runs_nothing(tmp_path):
    out = tmp_path / "never"
    proc = subprocess.run([sys.executable, "-m", "lightning_module.select_grasps", "k=4", f"out={out}",
                           "force_rule.kind=object_force", "dataset=DATA", "--cfg", "job"],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    cfg = yaml.safe_load(proc.stdout)
    assert cfg["k"] == 4 and cfg["force_rule"] == {"kind": "object_force", "source": None, "direct_levels": False}
    assert list(cfg)[: len(USER_FIRST)] == USER_FIRST and not out.exists()
    assert sg.main(["--cfg", "hydra"]) == 2  # the only config there is: the job's


@pytest.mark.parametrize("checkpoint,factors", [(None, None), ("m.ckpt", ["checkpoint", "object_force"])])
def test_the_result_keeps_its_keys_and_derives_baseline_and_prior(tmp_path, monkeypatch, checkpoint, factors):
    stub = SimpleNamespace(modalities=["vision"])
    monkeypatch.setattr(sg, "load_predictor", lambda c, d=None: stub)
    monkeypatch.setattr(sg, "force_rule", lambda kind, source: SimpleNamespace(modalities=[], kind=kind, source=source))
    monkeypatch.setattr(sg, "ProductPredictor", lambda fs: SimpleNamespace(modalities=["vision"], factors=fs))
    monkeypatch.setattr(sg, "evaluate_selection", lambda env_for, predictor, splits, cfg, on_result: {"splits": {}})
    cfg = SelectionConfig(checkpoint=checkpoint, objects=["box:60x30x60@0.1"], out=str(tmp_path),
                          force_rule={"kind": "object_force", "source": "DATA"})  # fmt: skip
    sg.run(cfg)
    result = json.loads((tmp_path / "grasp_selection.json").read_text())
    assert list(result) == ["splits", "checkpoint", "baseline", "prior", "factors", "modalities", "scales", "config"]
    assert result["baseline"] == (None if checkpoint else "object_force")
    assert result["prior"] == ("object_force" if checkpoint else None) and result["factors"] == factors
    assert result["config"]["force_rule"] == {"kind": "object_force", "source": "DATA", "direct_levels": False}
    with pytest.raises(ValueError, match="checkpoint= is required .* or force_rule.kind="):
        sg.run(SelectionConfig(objects=["a"]))
