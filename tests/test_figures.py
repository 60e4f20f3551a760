"""One set of figures: the README's controls and results tables are what the one record
(``docs/figures.json``) and the controls' one text (``studio.controls_text``) render to, the page's
hints are those words, and docs/performance.md agrees with the record where it gives the same
figure. Editing a figure in the README (or the record) alone fails here."""
import json
import re
from pathlib import Path

import pytest

from studio.controls_text import CONTROLS, HINTED, hint, readme_rows
from studio.figures import RECORD, figures, readme_disagreements, render, results_rows, value_text

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_every_figure_has_its_record_command_and_commit():
    figs = figures()
    assert len(figs) > 40
    for key, f in figs.items():
        assert f["record"] and f["command"] and f["commit"], key
        assert f["commit"] != "HEAD", f"{key}: the record names the commit it was measured at"
        if f["record"].startswith("docs/"):
            assert (ROOT / f["record"].split(" ")[0]).exists(), f"{key}: {f['record']} does not exist"


def test_the_readme_says_what_the_record_says():
    assert readme_disagreements(README) == []


def test_a_figure_edited_in_the_readme_alone_is_caught():
    row = next(r for r in results_rows() if r.startswith("| G1 |"))
    assert row in README
    edited = README.replace(row, row.replace(f"physics {value_text('g1_sim_rtf')}×", "physics 14×"))
    assert edited != README and readme_disagreements(edited) != []


def test_a_figure_edited_in_the_record_alone_is_caught(tmp_path):
    data = json.loads(RECORD.read_text())
    data["figures"]["g1_ik_ms"]["value"] = 1.3
    other = tmp_path / "figures.json"
    other.write_text(json.dumps(data))
    assert readme_disagreements(README, other) != []


def test_the_pages_hints_are_the_readmes_words():
    from studio.gui import HINTS

    for name in HINTED:
        assert HINTS[name] == hint(name)
    # the words agree with each other: frames, not tokens; steps promise nothing the figures do not show
    for name, c in CONTROLS.items():
        assert "token" not in (c.does + c.trades).lower(), name
    assert "cleaner" not in hint("steps") and "did not make the dance measurably better" in hint("steps")
    assert "weighs more" in hint("l_hist") and "counts less" not in hint("l_hist")


def test_performance_md_agrees_with_the_record_on_the_tick_and_the_g1():
    perf = (ROOT / "docs" / "performance.md").read_text()
    assert render("| G1 retargeting (mink IK) | {g1_ik_ms} ms per frame") in perf
    assert render("| G1 physics at 200 Hz with the pelvis harness | {g1_sim_rtf}× real time;") in perf
    assert render("| p50 {tick_p50_ms} ms, p99 {tick_p99_ms} ms; latency {latency_frames} frames ({latency_ms} ms) |") in perf
    assert "1.3 ms of IK" not in README  # the figure an older README had beside the record's
    # each physics speed the README gives is its tracker's: the learned controller's and the harness's
    assert render("a simulation at {g1_twist2_rtf}× real time on one core (the learned controller; the harnessed "
                  "tracker {g1_sim_rtf}×") in README


@pytest.mark.parametrize("template", ["{missing_figure}"])
def test_an_unknown_figure_is_refused_with_its_name(template):
    with pytest.raises(KeyError, match="missing_figure"):
        render(template)


def test_readme_rows_cover_both_tables():
    n_ctl = len(re.findall(r"^\| (?!control \|)(?!---)[^|]+\| [^|]+\| [^|]+\| [^|]+\|$", README.split("## Bringing")[0], re.M))
    assert len(readme_rows()) == n_ctl, "every row of the controls table comes from studio.controls_text"
