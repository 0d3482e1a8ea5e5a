"""`tomocompare bench`: assembling BENCHMARKS.md and the Pareto plots (nothing is run here)."""

import numpy as np
from matplotlib.image import imread

from tomocompare.commands.bench import STAGES, pareto_plot, run_benchmarks


def test_assembles_every_stage_page_without_running(tmp_path):
    out = run_benchmarks(STAGES, quick=True, out=tmp_path / "BENCHMARKS.md", execute=False)
    text = out.read_text()
    assert text.startswith("# Benchmarks") and "cores" in text
    for stage in STAGES:
        assert f"| {stage} |" in text  # one summary row per stage


def test_pareto_plot_draws_the_front(tmp_path):
    rows = [{"case": "a", "time_s": t, "error": e, "error_metric": "relative error"}
            for t, e in [(0.1, 1e-2), (1.0, 1e-3), (2.0, 5e-3), (10.0, 1e-4)]]
    path = tmp_path / "p.png"
    pareto_plot(rows, path, "test")
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and np.std(img) > 0
    pareto_plot([{"case": "a", "time_s": None, "error": 1.0}], tmp_path / "none.png", "empty")
    assert not (tmp_path / "none.png").exists()  # nothing to plot, no file
