"""The report end to end: files, their columns and numbers, figures, HTML, the CLI."""

from __future__ import annotations

import base64
import re

import numpy as np
import pandas as pd
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from PIL import Image

from analysis import plots
from analysis.cli import main
from analysis.distributions import preference_table
from analysis.report import write_report
from analysis.schema import validate_responses
from analysis.simulate import simulate_responses


@pytest.fixture(scope="module")
def responses_csv(tmp_path_factory):
    data = simulate_responses(
        n_participants=12, experiments=("static", "misaligned"), sd_participant=0.5,
        effects={"engagement": 0.6, "expressiveness": 1.0}, p_catch_fail=0.15,
        p_incomplete=0.1, seed=7)
    path = tmp_path_factory.mktemp("resp") / "responses.csv"
    data.to_csv(path, index=False)
    return path


@pytest.fixture(scope="module")
def report(responses_csv, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    result = write_report(responses_csv, out, n_boot=100, seed=1, method_label="B2F")
    return out, result


def test_report_files_and_numbers(report, responses_csv):
    out, result = report
    prefs = pd.read_csv(out / "preferences.csv")
    assert list(prefs.columns) == ["experiment", "question", "category", "count", "percent"]
    # percentages of each experiment x question sum to 100; counts to the retained answers
    sums = prefs.groupby(["experiment", "question"])["percent"].sum()
    assert np.allclose(sums, 100)
    retained = result.exclusions.retained
    main_rows = retained[retained["kind"] == "main"]
    n = main_rows.groupby(["experiment", "question"]).size()
    assert prefs.groupby(["experiment", "question"])["count"].sum().sort_index().tolist() == \
        n.sort_index().tolist()
    # the same table as computing it directly on the retained answers
    pd.testing.assert_frame_equal(prefs, preference_table(retained), check_dtype=False)

    st = pd.read_csv(out / "stats.csv")
    assert len(st) == 6  # 2 experiments x 3 questions
    for col in ("n_answers", "n_participants", "net", "net_ci_low", "net_ci_high", "wilcoxon_W",
                "wilcoxon_p", "wilcoxon_p_holm", "sign_p", "sign_p_holm", "rank_biserial",
                "rb_ci_low", "rb_ci_high", "model_beta", "model_ci_low", "model_p_holm"):
        assert col in st.columns, col
    assert (st["net_ci_low"] <= st["net"]).all() and (st["net"] <= st["net_ci_high"]).all()
    assert (st["wilcoxon_p_holm"] >= st["wilcoxon_p"] - 1e-12).all()

    by_exp = pd.read_csv(out / "flow_by_experiment.csv")
    assert set(by_exp["experiment"]) == {"static", "misaligned"}
    assert by_exp.loc[by_exp["step"] == "retained", "remaining"].sum() == \
        retained["participant"].nunique()
    excl = pd.read_csv(out / "exclusions.csv")
    assert list(excl.columns) == ["participant", "rule", "all_rules"]
    flow = pd.read_csv(out / "flow.csv")
    assert flow["step"].tolist() == ["recruited", "incomplete", "catch", "duplicate_worker",
                                     "retained"]
    raw = validate_responses(pd.read_csv(responses_csv, dtype=str, keep_default_na=False))
    assert flow["remaining"].iloc[0] == raw["participant"].nunique() == 24
    assert flow["remaining"].iloc[-1] == 24 - len(excl) == retained["participant"].nunique()
    assert len(excl) > 0  # the simulation has catch failures and incomplete participants


def test_report_documents(report):
    out, result = report
    md = (out / "report.md").read_text()
    for needle in ("## Participant flow", "## Preferences per question", "## Methods",
                   "figures/preferences.png", "method='holm'", "cluster bootstrap",
                   "zero method 'wilcox'", "cluster-robust", "## Results"):
        assert needle in md, needle
    # the results sentences carry the numbers of stats.csv
    st = result.stats.iloc[0]
    assert (f"{st['pct_method']:.1f}% of answers favoured B2F" in md
            and f"net {st['net']:+.1f} points" in md)
    html = (out / "report.html").read_text()
    images = re.findall(r'src="data:image/png;base64,([^"]+)"', html)
    assert len(images) == len(result.figures) == 6  # preferences, 2 clips, 2 participants, bias
    assert 'src="figures' not in html  # self-contained
    first = base64.b64decode(images[0])
    assert first == (out / "figures" / "preferences.png").read_bytes()


def test_figures_are_real_images(report):
    out, _ = report
    for name in ("preferences", "clips_static", "participants_misaligned", "side_bias"):
        with Image.open(out / "figures" / f"{name}.png") as im:
            assert im.width > 500 and im.height > 300
            px = np.asarray(im.convert("RGB"))
            # something is drawn: a good share of non-white pixels, several colours
            assert (px.min(axis=2) < 200).mean() > 0.03
        svg = (out / "figures" / f"{name}.svg").read_text()
        assert svg.lstrip().startswith("<?xml") and "<svg" in svg


def test_preference_bar_segments_are_centred(report):
    _, result = report
    ax = plots.plot_preferences(result.preferences, "static", method_label="B2F")
    assert isinstance(ax, Axes) and isinstance(ax.figure, Figure)
    # "no difference" bars straddle 0 symmetrically; widths are the percentages
    nd = [p for p in ax.patches if p.get_label() == "No difference" or
          p.get_facecolor()[:3] == pytest.approx(
              tuple(int(plots.PALETTE["no_difference"][i:i + 2], 16) / 255 for i in (1, 3, 5)))]
    prefs = result.preferences
    expected = prefs[(prefs["experiment"] == "static") &
                     (prefs["category"] == "no_difference")]["percent"].tolist()
    assert sorted(p.get_width() for p in nd) == pytest.approx(sorted(expected))
    for p in nd:
        assert p.get_x() == pytest.approx(-p.get_width() / 2)
    # an ax passed in is drawn on and returned
    fig = Figure()
    given = fig.add_subplot()
    assert plots.plot_side_bias(result.side_bias, ax=given) is given


def test_cli_writes_report(responses_csv, tmp_path, capsys):
    out = tmp_path / "out"
    code = main([str(responses_csv), "--out", str(out), "--bootstrap", "50", "--seed", "2",
                 "--exclusions", "incomplete", "catch", "straight_line", "--no-model"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "retained" in printed and "report.html" in printed
    flow = pd.read_csv(out / "flow.csv")
    assert flow["step"].tolist() == ["recruited", "incomplete", "catch", "straight_line",
                                     "retained"]
    assert "model_beta" not in pd.read_csv(out / "stats.csv").columns


def test_cli_bad_input(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.csv"):
        main([str(tmp_path / "missing.csv"), "--out", str(tmp_path / "o")])
    bad = tmp_path / "bad.csv"
    bad.write_text("study,participant\nx,p1\n")
    with pytest.raises(ValueError, match="missing column"):
        main([str(bad), "--out", str(tmp_path / "o")])
    good = tmp_path / "good.csv"
    simulate_responses(n_participants=3).to_csv(good, index=False)
    with pytest.raises(ValueError, match="unknown exclusion rule 'x'"):
        main([str(good), "--out", str(tmp_path / "o"), "--exclusions", "x"])
    with pytest.raises(ValueError, match="no main-trial answers left"):
        write_report(simulate_responses(n_participants=3, p_catch_fail=1.0), tmp_path / "o")


def test_html_tables_show_no_missing_markers(report):
    out, _ = report
    html = (out / "report.html").read_text()
    assert "&lt;NA&gt;" not in html and "<NA>" not in html and ">nan<" not in html
