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
    fmt = axes[0, 0].xaxis.get_major_formatter()   # env-step ticks in thousands, short enough not to overlap
    assert [fmt(v, 0) for v in (0.0, 500.0, 175000.0, 1.5e6)] == ["0", "500", "175k", "1.5M"]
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


def test_t975_rounds_welch_dof_down_and_is_normal_from_31():
    from marl_vaa.evaluate import t975

    assert t975(1) == 12.706 and t975(2.7) == 4.303 and t975(30) == 2.042
    assert t975(31) == pytest.approx(1.95996, abs=1e-4)
    with pytest.raises(ValueError, match="dof >= 1"):
        t975(0.5)


class _Cells:
    """A cell cache stand-in: get(source, scenario) from {(source, scenario): [per-episode D_dB]}."""

    def __init__(self, data):
        self.data = data

    def get(self, src, sc):
        eps = [{"D_dB": v} for v in self.data[(src, sc)]]
        return {"summary": {"D_dB": float(np.mean(self.data[(src, sc)]))}, "episodes": eps}


def test_difference_is_welch_over_seeds_and_paired_over_episodes_with_one_seed():
    from marl_vaa.evaluate import t975
    from marl_vaa.experiments.tables import difference, seed_means

    scs = ["a", "b"]
    data = {(f"A{s}", sc): [1.0 + s, 1.0 + s] for s in range(3) for sc in scs}
    data.update({(f"B{s}", sc): [3.0 + 2 * s, 3.0 + 2 * s] for s in range(2) for sc in scs})
    cells = _Cells(data)
    A, B = {s: f"A{s}" for s in range(3)}, {s: f"B{s}" for s in range(2)}
    assert seed_means(cells, A, scs, "D_dB") == {0: 1.0, 1: 2.0, 2: 3.0}
    d = difference(cells, A, B, scs)
    va, vb = np.var([1, 2, 3], ddof=1) / 3, np.var([3, 5], ddof=1) / 2
    dof = (va + vb) ** 2 / (va ** 2 / 2 + vb ** 2 / 1)
    assert d.mean == pytest.approx(2.0) and d.basis == "seeds" and d.n_seeds == 2
    assert d.ci == pytest.approx(t975(dof) * math.sqrt(va + vb))
    # one seed each: the per-episode differences on the shared held-out episodes
    one = _Cells({("x", "a"): [1.0, 2.0, 4.0], ("y", "a"): [2.0, 2.5, 4.0]})
    e = difference(one, {0: "x"}, {0: "y"}, ["a"])
    assert e.basis == "episodes" and e.mean == pytest.approx(0.5) and e.ci > 0
    # one seed against two: the mean difference without a CI
    f = difference(cells, {0: "A0"}, B, scs)
    assert f.mean == pytest.approx(3.0) and math.isnan(f.ci)


def test_variants_are_set_beside_the_plain_policy_with_what_differs():
    from pathlib import Path

    from marl_vaa.experiments import load_experiment
    from marl_vaa.experiments.tables import base_of, setting_changes, variant_pairs
    from marl_vaa.report.comparison import by_kind, policy_kind, setting_of

    exp = load_experiment(Path(__file__).resolve().parent.parent / "configs" / "experiments" / "comparison.yaml")
    assert base_of(exp, "mappo") == "mappo_centroid" and base_of(exp, "ppo_la") == "ppo_la_flat"
    pairs = {(b, v): ps for b, v, ps in variant_pairs(exp)}
    assert set(pairs) == {("mappo_centroid", "mappo_phasor"), ("mappo_centroid", "mappo_mlp"),
                          ("mappo_centroid", "mappo_no_wind"), ("ppo_la_flat", "ppo_la_shared"),
                          ("mappo_centroid", "mappo_centroid_tuned"), ("mappo_centroid_tuned", "mappo_phasor_tuned"),
                          ("mappo_phasor_tuned", "mappo_phasor_prior")}
    assert pairs[("mappo_centroid", "mappo_centroid_tuned")] == ["realistic-8", "realistic-16"]
    tuned = {k for k, _, _ in setting_changes(exp, "mappo_centroid", "mappo_centroid_tuned", "realistic-8")}
    assert "train.total_env_steps" in tuned and "env.shared" not in tuned   # the budget is named with the change
    # the nearest earlier policy, not the plain one: the tuned phasor variant differs from the tuned centroid
    # variant in the shared number alone
    assert setting_changes(exp, "mappo_centroid_tuned", "mappo_phasor_tuned", "realistic-16") == [
        ("env.shared", "centroid", "phasor")]
    assert pairs[("mappo_centroid", "mappo_mlp")] == ["realistic-8"]
    assert setting_changes(exp, "mappo_centroid", "mappo_phasor", "realistic-16") == [("env.shared", "centroid", "phasor")]
    mlp = dict((k, (a, b)) for k, a, b in setting_changes(exp, "mappo_centroid", "mappo_mlp", "realistic-8"))
    assert mlp == {"train.recurrent": (True, False)}  # the same budget: only the memory differs
    assert ("train.wind_input", "observed", "zeros") in setting_changes(exp, "mappo_centroid", "mappo_no_wind", "realistic-8")
    assert [setting_of(p) for p in exp.presets] == ["paper", "paper", "realistic", "realistic"]
    kinds = {n: policy_kind(exp, n) for n in exp.learned() + exp.fixed_policies}
    assert kinds["mappo_phasor"] == "decentralised, learned" and kinds["sb3_sac"] == "centralised, learned"
    assert kinds["kalman_rule"] == "decentralised rule" and kinds["static"] == "no recovery"
    assert kinds["oracle"] == kinds["clairvoyant"] == "reference (knows the true state)"
    order = by_kind(exp, ["oracle", "phase_rule", "ppo_la_flat", "static", "mappo_phasor"])
    assert order == ["mappo_phasor", "ppo_la_flat", "phase_rule", "static", "oracle"]


def test_series_styles_never_repeat_and_the_headline_has_the_references():
    names = [f"p{i}" for i in range(17)]
    sty = plots.series_styles(names)
    assert len({(c, ls, hollow) for c, ls, hollow in sty.values()}) == 17
    assert sty["p0"][1] == "-" and sty["p10"][1] == "--" and sty["p10"][0] == sty["p0"][0] and sty["p10"][2]
    assert {"kalman_rule", "consensus_rule", "phase_rule"} <= set(figures.HAND_MADE) and "oracle" not in figures.HAND_MADE
    overall = {"mappo": _est(5.0), "kalman_rule": _est(4.5), "phase_rule": _est(4.0), "oracle": _est(7.0),
               "clairvoyant": _est(8.0)}
    head = figures.headline_policies(overall, ["mappo"], ["phase_rule", "kalman_rule", "oracle", "clairvoyant"])
    assert head == ["mappo", "kalman_rule", "oracle", "clairvoyant"]
    assert figures.headline_names(head)["clairvoyant"] == "clairvoyant (ceiling, not causal)"


def test_training_curves_seed_mean_draws_one_bold_line_per_policy():
    rows = lambda off: [{"env_steps": 10.0 * i, "D_dB": float(i % 3) + off} for i in range(40)]  # noqa: E731
    plt = plots.offscreen_pyplot()
    fig, axes = plt.subplots(1, 1, squeeze=False)
    plots.draw_training_curves(axes[0], {"MAPPO": [rows(0.0), rows(2.0), rows(4.0)[:20]], "PPO-LA": [rows(1.0)]},
                               keys=("D_dB",), window=5, seed_mean=True)
    lines = axes[0, 0].get_lines()
    labelled = [ln for ln in lines if not ln.get_label().startswith("_")]
    assert [ln.get_label() for ln in labelled] == ["MAPPO (mean of 3 seeds)", "PPO-LA"]
    assert len(lines) == 4 + 2  # a thin rolling mean per run, a bold mean per policy
    bold = labelled[0].get_ydata()
    thin = [ln.get_ydata() for ln in lines[:3]]
    assert bold[5] == pytest.approx((thin[0][5] + thin[1][5] + thin[2][5]) / 3)
    assert bold[30] == pytest.approx((thin[0][30] + thin[1][30]) / 2)  # the short run ends at step 190
    plt.close(fig)


def test_headline_keeps_each_overall_table_with_its_heading_and_without_its_notes():
    from marl_vaa.report.publish import headline

    body = ("## paper-8, motion hold\n\n### Overall, paper-8, motion hold (x)\n\n| a |\n|---|\n| 1 |\n\n"
            "Units and direction: D ...\n\nEpisodes per cell ...\n\n### D by wind\n\n| b |\n\n"
            '<a id="realistic-16-drift"></a>\n\n## realistic-16, motion drift\n\n'
            "### Overall, realistic-16, motion drift (x)\n\n| c |\n\n<a id=\"next\"></a>\n\n| d |\n")
    text = headline(body)
    assert "### Overall, paper-8, motion hold (x)" in text and "### Overall, realistic-16, motion drift (x)" in text
    assert "| 1 |" in text and "| c |" in text
    assert "Units and direction" not in text and "| b |" not in text and "| d |" not in text and "<a id" not in text
