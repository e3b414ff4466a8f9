"""Every headline table on a study page is what its committed artefacts give: `lightning_module.studies.tables`
renders each from the CSVs and compressed runs under docs/results/<study>/, and the page must hold it verbatim."""

import contextlib
import io
from pathlib import Path

import pytest

from lightning_module.studies import selection_table, tables

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results"


def _page(study: str) -> str:
    return (RESULTS / study / "README.md").read_text()


def _assert_on_page(study: str, rendered: dict[str, str]) -> None:
    page = _page(study)
    for name, md in rendered.items():
        assert md in page, f"docs/results/{study}/README.md no longer holds its {name!r} table as regenerated:\n{md}"


@pytest.mark.parametrize("study", ["grip-study", "stability-study", "probe-study", "demo", "real-scans"])
def test_csv_tables_are_on_their_page(study):
    rendered = tables.tables(RESULTS / study)
    assert rendered
    _assert_on_page(study, rendered)


def test_grip_study_table1_has_its_baselines():
    table1 = tables.tables(RESULTS / "grip-study")["Table I"]
    for row in ("| V+F | 84.2 ± 2.8 |", "| *per-object majority* | 55.1 ± 0.5 |", "| *mass rule* (success iff mass",
                "| *Coulomb rule", "| *one force threshold per object* | 88.9 |"):
        assert row in table1


def test_grasp_selection_tables_are_on_the_page():
    rendered = tables.tables(RESULTS / "grasp-selection")
    assert set(rendered) == {"every arm", "force table", "headroom"}
    _assert_on_page("grasp-selection", rendered)


def test_selection_table_on_the_committed_runs_prints_the_committed_output():
    folder = RESULTS / "grasp-selection"
    runs = {kind: [str(p) for p in tables._runs(folder, kind, tables.SELECTION_SEEDS)]
            for kind in ("deployable", "restore", "analytic")}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        selection_table.main(["--deployable", *runs["deployable"], "--restore", *runs["restore"],
                              "--clean", *runs["analytic"]])
    committed = (folder / "selection_table.txt").read_text()
    command, _, body = committed.partition("\n")
    assert command.startswith("$ python -m lightning_module.studies.selection_table")
    assert out.getvalue() == body
