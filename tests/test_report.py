"""The report package: the mean ± CI formatter, the provenance header, the training-curve plot, the
headline figure's series, and the comparison report's reading of the cell cache."""

import math

import numpy as np
import pytest
import torch

from marl_vaa.experiments.stats import MetricEstimate
from marl_vaa.report import figures, plots
from marl_vaa.report.comparison import format_estimate
from marl_vaa.report.text import format_mean_ci, metric_notes, provenance

torch.set_num_threads(1)


def test_format_mean_ci_is_the_one_format():
    assert format_mean_ci(1.234, 0.5) == "1.23 ± 0.50"
    assert format_mean_ci(1.234, float("nan")) == "1.23"
    assert format_mean_ci(1.234, None, 3, "†") == "1.234†"
    assert format_mean_ci(None, 1.0) == "n/a" and format_mean_ci(float("nan"), 1.0) == "n/a"
    assert format_estimate(MetricEstimate(2.0, 0.25, 3, "seeds")) == "2.00 ± 0.25"
    assert format_estimate(MetricEstimate(2.0, 0.25, 1, "episodes")) == "2.00 ± 0.25†"
    assert format_estimate(MetricEstimate(float("nan"), float("nan"), 0, "none")) == "n/a"


def test_provenance_and_metric_notes():
    line = provenance("marl-vaa compare --config x.yaml", 1, when="2030-01-02")
    assert line.startswith("Produced by `marl-vaa compare --config x.yaml` on 2030-01-02 (")
    assert f"torch {torch.__version__}, 1 torch thread(s), CPU)." in line
    notes = metric_notes(["D_dB", "M_dB"])
    assert "higher is better" in notes and "lower is better" in notes
    assert "M > 0 dB means a sidelobe stronger than the beam toward the BS" in notes


def test_rolling_mean_is_trailing_and_skips_nan():
    r = plots.rolling_mean([1.0, 3.0, float("nan"), 5.0], 2)
    assert r[0] == 1.0 and r[1] == 2.0 and r[2] == 3.0 and r[3] == 5.0
    assert math.isnan(plots.rolling_mean([float("nan")], 3)[0])
    assert plots.default_window(10) == 1 and plots.default_window(400) == 20 and plots.default_window(10**5) == 50


def test_training_curves_figure_draws_raw_and_rolling_mean(tmp_path):
    rows = [{"env_steps": 10.0 * i, "wall_time_s": float(i), "D_dB": float(i % 3), "M_dB": -1.0, "reward_mean": 0.1 * i}
            for i in range(60)]
    path = tmp_path / "curves.png"
    assert plots.training_curves_figure({"MAPPO": [rows, rows[:30]], "PPO-LA": [rows]}, path, "title",
                                        x_keys=("env_steps", "wall_time_s"))
    assert path.stat().st_size > 10_000
    # one raw and one rolling-mean line per run and quantity, the rolling mean smoother than the raw curve
    plt = plots.offscreen_pyplot()
    fig, axes = plt.subplots(1, 1, squeeze=False)
    plots.draw_training_curves(axes[0], {"MAPPO": [rows]}, keys=("D_dB",), window=6, references={"oracle": 2.5})
    lines = axes[0, 0].get_lines()
    raw, smooth = lines[0].get_ydata(), lines[1].get_ydata()
    assert len(lines) == 3 and np.nanstd(smooth[6:]) < np.nanstd(raw[6:])
    plt.close(fig)
    # nothing to draw: the file is written and the function says so
    assert not plots.training_curves_figure({"MAPPO": [[]]}, tmp_path / "empty.png", "t")
    assert (tmp_path / "empty.png").is_file()


def _est(d):
    return {"D_dB": MetricEstimate(d, 0.1, 2, "seeds"), "M_dB": MetricEstimate(-d, 0.1, 2, "seeds")}


def test_headline_figure_has_few_series_and_shared_scales(tmp_path):
    overall = {"mappo": _est(5.0), "ppo_la": _est(6.0), "sac": _est(float("nan")), "static": _est(2.0),
               "phase_rule": _est(4.0), "oracle": _est(7.0)}
    head = figures.headline_policies(overall, ["mappo", "ppo_la", "sac"], ["static", "phase_rule", "oracle"])
    assert head == ["ppo_la", "phase_rule", "oracle"]
    assert figures.headline_policies(overall, [], ["static"]) == ["static"]
    winds, speeds = ["dryden", "shear"], [3.0, 6.0]
    rows = {(p, w, v): _est(overall[p]["D_dB"].mean + v / 10) for p in head for w in winds for v in speeds}
    plt = plots.offscreen_pyplot()
    path = tmp_path / "speed.png"
    figures.d_m_vs_speed(rows, head, winds, speeds, "paper-8", path)
    assert path.stat().st_size > 10_000
    fig = figures.speed_figure(rows, head, winds, speeds, "paper-8")
    axes = fig.axes
    assert len(axes) == 4 and len(fig.legends) == 1  # the legend is the figure's, outside the panels
    assert axes[0].get_shared_y_axes().joined(axes[0], axes[1]) and axes[2].get_shared_y_axes().joined(axes[2], axes[3])
    assert len(axes[0].get_legend_handles_labels()[1]) == 3 and axes[0].get_legend() is None
    plt.close(fig)


def test_render_uses_the_physics_beam_window():
    from marl_vaa.config import load_env_config
    from marl_vaa.core import SwarmCore
    from marl_vaa.envs.render import render_rgb
    from marl_vaa.physics.pattern import beam_window

    core = SwarmCore(load_env_config("paper-8", sampler_params={"n_points": 256, "antipodal": True}), n_envs=1, seed=0)
    core.reset(seed=0)
    off, pat = beam_window(core, 0, n=31)
    assert off.shape == (31,) and pat.shape == (31, 31)
    assert pat.max() <= 1e-6 and pat[15, 15] == pytest.approx(pat.max(), abs=1e-6)  # calibrated: peak on the BS
    img = render_rgb(core)
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
