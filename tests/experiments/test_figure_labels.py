"""The reward curves say what they show: the band only for several seeds, the cost's unit of
each problem (T in s for minimum time, J of eq. (7) otherwise), in the panel's axis label."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from experiments import plots  # noqa: E402
from tests.experiments.test_plots import _row  # noqa: E402


def _figure(rows):
    fig = plots.curves_figure(rows, "evaluations")
    try:
        title = fig._suptitle.get_text()
        labels = {ax.get_title(): ax.get_ylabel() for ax in fig.axes if ax.get_visible()}
        bands = sum(len(ax.collections) for ax in fig.axes)
    finally:
        plt.close(fig)
    return title, labels, bands


def test_one_seed_is_not_called_a_median_and_has_no_band():
    rng = np.random.default_rng(0)
    title, _, bands = _figure([_row("p1", "cmaes", 0, rng), _row("p1", "sa", 0, rng)])
    assert "median" not in title and "interquartile" not in title
    assert "one run per line" in title
    assert bands == 0


def test_several_seeds_give_the_median_and_the_band():
    rng = np.random.default_rng(1)
    title, _, bands = _figure([_row("p1", "cmaes", s, rng) for s in range(3)])
    assert "median over seeds, interquartile band" in title
    assert bands >= 1


def test_cost_units_follow_each_problem():
    rng = np.random.default_rng(2)
    _, labels, _ = _figure([_row("p1", "cmaes", 0, rng), _row("p3", "cmaes", 0, rng)])
    assert "T, s" in labels["p1"]  # p1: minimum time (alpha = 0)
    assert "J of eq. (7)" in labels["p3"]  # p3: alpha = 0.7, J is not a time
