import pytest
import numpy as np

from lab.cuer import recognize, report


def _analysis(shift_ms: float, seed: int) -> recognize.Analysis:
    """An analysis whose measured delays are the given ones plus shift_ms and noise."""
    rng = np.random.default_rng(seed)
    an = recognize.Analysis()
    an.settings = {"pooling": 1.0, "competition": "neighbours", "stride": 2}
    for k in ("CV", "C", "V"):
        for a in ("shape", "position"):
            g = {e: list(rng.normal(-150, 40, 30)) for e in ("onset", "offset", "target")}
            an.given.setdefault(k, {})[a] = g
            an.phasing.setdefault(k, {})[a] = {e: [v + shift_ms + rng.normal(0, 5) for v in g[e]] for e in g}
    an.shape_confusion += np.eye(9, dtype=int) * 10
    an.placement_confusion += np.eye(6, dtype=int) * 10
    an.placement_confusion[0, 1] = 2
    an.head_shares = list(rng.normal(0.08, 0.04, 50))
    an.tips = [(p, rng.normal(0, 5, 3) + 30 * p) for p in range(6) for _ in range(10)]
    return an


def test_summary_counts_the_table_ii_cells_within_tolerance():
    s = recognize.summary(_analysis(0.0, 0))
    assert s["phasing_cells"] == 18 and s["phasing_cells_within_20ms"] == 18
    late = recognize.summary(_analysis(30.0, 1))
    assert late["phasing_cells_within_20ms"] == 0 and 25 < late["phasing_max_deviation_ms"] < 35
    assert late["phasing_deviation_ms"]["V"]["position"]["onset"] > 25      # signed: measured later than given


def test_table_ii_shows_measured_given_paper_and_the_deviation():
    s = recognize.summary(_analysis(30.0, 2))
    t2 = report.tables(s)["table2_phasing.md"]
    assert "0 of 18 cells" in t2 and "competition neighbours" in t2
    row = next(line for line in t2.splitlines() if line.startswith("| V | position"))
    assert row.count("/") == 6 and row.count("+") == 3 and "-324" in row


@pytest.mark.slow
def test_instrument_comparison_writes_a_table_row_and_a_bar_group_per_instrument(tmp_path):
    rows = {"good": recognize.summary(_analysis(0.0, 3)), "late": recognize.summary(_analysis(30.0, 4))}
    files = report.write_instruments(rows, tmp_path)
    text = (tmp_path / "table2_instruments.md").read_text()
    assert "| good | 100.00 |" in text and "| 18/18 |" in text and "| 0/18 |" in text
    assert text.count("\n| late |") == 1
    assert all(f.stat().st_size > 0 for f in files)


@pytest.mark.slow
def test_report_without_an_example_sentence_lists_only_the_files_it_wrote(tmp_path):
    an = _analysis(0.0, 5)
    files = report.write(an, recognize.summary(an), tmp_path)
    assert all(f.exists() for f in files) and not (tmp_path / "fig8_probabilities.png").exists()
    assert {f.name for f in files} >= {"table1_confusion.md", "fig6_head_share.png", "fig9_phasing.png"}
