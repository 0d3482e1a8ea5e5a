"""`tomocompare bench`: assembling BENCHMARKS.md and the Pareto plots (nothing is run here)."""

from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from analysis import InputError
from tomocompare.cli import main
from tomocompare.commands.bench import STAGES, benchmarks_dir, pareto_front, pareto_plot, run_benchmarks

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


def test_assembles_every_stage_page_without_running(tmp_path):
    out = run_benchmarks(STAGES, quick=True, out=tmp_path / "BENCHMARKS.md", execute=False, benchmarks=BENCHMARKS)
    text = out.read_text()
    assert text.startswith("# Benchmarks") and "cores" in text
    for stage in STAGES:
        assert f"| {stage} |" in text  # one summary row per stage
    plotted = sorted(p.name for p in (tmp_path / "benchmarks" / "plots").glob("*.png"))
    assert plotted and all(f"](benchmarks/plots/{name})" in text for name in plotted)  # links resolve beside it


def test_pareto_plot_draws_the_front(tmp_path):
    rows = [{"case": "a", "time_s": t, "error": e, "error_metric": "relative error"}
            for t, e in [(0.1, 1e-2), (1.0, 1e-3), (2.0, 5e-3), (10.0, 1e-4)]]
    path = tmp_path / "p.png"
    pareto_plot(rows, path, "test")
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and np.std(img) > 0
    pareto_plot([{"case": "a", "time_s": None, "error": 1.0}], tmp_path / "none.png", "empty")
    assert not (tmp_path / "none.png").exists()  # nothing to plot, no file


def test_pareto_front_keeps_exactly_the_undominated_points():
    pts = [(1.0, 0.5), (2.0, 0.1), (0.5, 0.9), (3.0, 0.2), (2.0, 0.0), (0.5, 1.0)]
    # (3, 0.2) is beaten by (2, 0); (2, 0.1) by (2, 0); (0.5, 1.0) by (0.5, 0.9)
    assert pareto_front(pts) == [2, 0, 4]


def test_pareto_plot_draws_one_panel_per_metric_and_exact_zeros(tmp_path):
    rows = [{"case": "a", "time_s": 1.0, "error": 0.0, "error_metric": "m1"},
            {"case": "a", "time_s": 2.0, "error": 0.1, "error_metric": "m1"},
            {"case": "b", "time_s": 1.0, "error": 0.0, "error_metric": "m2"}]
    one = tmp_path / "one.png"
    two = tmp_path / "two.png"
    pareto_plot(rows[:2], one, "t")
    pareto_plot(rows, two, "t")
    assert imread(two).shape[0] > 1.8 * imread(one).shape[0]  # two panels stacked


def test_the_benchmarks_folder_is_given_or_found_in_the_current_folder(tmp_path, monkeypatch, capsys):
    """Issue 16: the folder came from the installed source tree (``parents[2]``) and ``sys.path``."""
    monkeypatch.chdir(BENCHMARKS.parent)
    assert benchmarks_dir() == Path.cwd() / "benchmarks"
    monkeypatch.chdir(tmp_path)  # not a checkout: a clear error naming the folder and the option
    with pytest.raises(InputError, match=r"benchmarks.*--benchmarks DIR"):
        benchmarks_dir()
    assert main(["bench", "--no-run"]) != 0
    assert "--benchmarks DIR" in capsys.readouterr().err
    out = tmp_path / "B.md"
    assert main(["bench", "--no-run", "--stage", "walls", "--benchmarks", str(BENCHMARKS), "-o", str(out)]) == 0
    assert "| walls |" in out.read_text()
