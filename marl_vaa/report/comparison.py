"""The comparison's ``report.md`` and figures, written from an experiment's stored runs and cells.

Everything here reads: the runs (``experiments.runs``), the cell cache (``CellCache.get``, which never
evaluates) and the measured paper values. :func:`write_report` draws the figures and writes the page.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Callable

from ..evaluate import MIN_GAP_DB
from ..experiments.cells import CellCache
from ..experiments.paper_values import PAPER_REPORTED, cached_paper_values
from ..experiments.plan import policies
from ..experiments.runner import RunTimes, progress_bar
from ..experiments.runs import plain_yaml, run_meta, stop_reason, stored_train_seconds
from ..experiments.spec import Experiment, RunSpec, Scenario, n_uavs_of
from ..experiments.stats import METRICS, MetricEstimate, estimate_of
from ..experiments.tables import best_learned, generalisation_tables, preset_tables
from ..experiments.traces import episode_trace
from ..runio import atomic_write_text, read_progress
from . import figures
from .figures import label
from .plots import training_curves_figure
from .text import format_mean_ci, metric_notes, provenance

# table column headers: the quantity, its unit and which way is better
METRIC_LABELS = {"D_dB": "D (dB, higher better)", "M_dB": "M train sampler (dB, lower better)",
                 "M_refined_dB": "M refined (dB, lower better)", "M_heldout_dB": "M held-out (dB, lower better)",
                 "reward": "reward (higher better)", "recovery_fraction": "recovery fraction (0-1, higher better)",
                 "separation_violations": "separation violations / episode (lower better)",
                 "latency_ms_per_decision": "latency (ms / decision, lower better)"}
MODEL_SECTION_9 = "docs/model.md, section 9 (The paper's reported numbers vs ours)"


def format_estimate(est: MetricEstimate, digits: int = 2) -> str:
    """``mean ± CI`` of an estimate, ``†`` when the CI is over evaluation episodes (one seed), ``n/a`` when empty."""
    if est.n_seeds == 0:
        return "n/a"
    return format_mean_ci(est.mean, est.ci, digits, "†" if est.basis == "episodes" else "")


def _digits(metric: str) -> int:
    return 3 if metric in ("latency_ms_per_decision", "recovery_fraction") else 2


class ComparisonReport:
    """Figures and markdown of one experiment's output folder."""

    def __init__(self, exp: Experiment, out: Path, cells: CellCache):
        self.exp, self.out, self.cells = exp, Path(out), cells
        self.fig_dir = self.out / "figures"

    def rel(self, p: Path) -> str:
        return os.path.relpath(p, self.out)

    # ------------------------------------------------------------------ figures
    def preset_figures(self, preset: str, tables: dict) -> dict:
        """Draw the figures of ``preset``; returns {kind: path} plus "best" (learned policy traced) and "ref"."""
        exp = self.exp
        self.fig_dir.mkdir(parents=True, exist_ok=True)
        pols = policies(exp)
        figs = {}
        if exp.algos:
            curves = {label(a): [read_progress(self.out / "runs" / RunSpec(a, preset, s).label) for s in exp.seeds]
                      for a in exp.algos}
            f = self.fig_dir / f"training_curves_{preset}.png"
            if training_curves_figure(curves, f, f"Training curves, {preset} ({len(exp.seeds)} seed(s) per algorithm; "
                                      "thin: raw progress rows, bold: rolling mean); training-time (stochastic) "
                                      "actions on the training wind (randomised per episode)"):
                figs["training"] = f
        f = self.fig_dir / f"d_vs_m_{preset}.png"
        figures.d_vs_m(tables["by_wind"], pols, exp.winds, preset, f)
        figs["d_vs_m"] = f
        head = figures.headline_policies(tables["overall"], exp.algos, exp.fixed_policies)
        f = self.fig_dir / f"speed_{preset}.png"
        figures.d_m_vs_speed(tables["by_ws"], head, exp.winds, exp.speeds, preset, f,
                             title=f"D and M against wind speed, {preset}: the best learned policy, the best hand-made "
                                   "policy and the oracle (error bars: 95% CI)", names=figures.headline_names(head))
        figs["speed"] = f
        f = self.fig_dir / f"speed_all_{preset}.png"
        figures.d_m_vs_speed(tables["by_ws"], pols, exp.winds, exp.speeds, preset, f)
        figs["speed_all"] = f
        figs.update(self.episode_figures(preset, tables["overall"]))
        return figs

    def episode_figures(self, preset: str, overall: dict) -> dict:
        exp = self.exp
        sc = Scenario(preset, exp.ref_wind, exp.ref_speed)
        cfg = exp.eval_env_config(sc)
        best = best_learned(exp, overall)
        traces = {"static": episode_trace(self.cells.policy("static"), cfg, exp.eval_seed)}
        if best is not None:
            traces[f"{label(best)} (seed {exp.seeds[0]})"] = episode_trace(
                self.cells.policy(RunSpec(best, preset, exp.seeds[0])), cfg, exp.eval_seed)
        traces["oracle"] = episode_trace(self.cells.policy("oracle"), cfg, exp.eval_seed)
        f1, f2 = self.fig_dir / f"beam_{preset}.png", self.fig_dir / f"displacement_{preset}.png"
        figures.beam(traces, cfg, preset, f1)
        figures.displacement(traces["static"], cfg, preset, f2)
        return {"beam": f1, "displacement": f2, "best": best, "ref": sc}

    # ------------------------------------------------------------------ text
    def stats_note(self) -> str:
        exp = self.exp
        return (f"± is the 95% confidence interval over the {len(exp.seeds)} training seeds "
                f"({', '.join(map(str, exp.seeds))}; Student t on the per-seed means, each the mean of {exp.episodes} "
                f"evaluation episodes per scenario). † marks values whose CI is over evaluation episodes instead "
                f"(pooled over the scenarios of the cell): the fixed policies, which do not depend on a training "
                f"seed, and learned ones when there is a single seed. M refined and M held-out are measured on the "
                + (f"first {exp.refined_episodes} episodes" if exp.refined_episodes != 1 else "first episode")
                + " of each cell at the last step only.")

    def training_table(self) -> list[str]:
        runs = self.exp.runs()
        if not runs:
            return []
        L = ["## Training runs", "", "| run | env steps | wall time (s) | env steps / s | finished | stopped by |",
             "|---|---|---|---|---|---|"]
        for spec in runs:
            meta = run_meta(self.out / "runs" / spec.label)
            steps, wall = meta.get("env_steps"), meta.get("wall_time_s")
            sps = f"{steps / wall:.0f}" if steps and wall else "-"
            stop = stop_reason(meta, self.exp.train_config(spec, self.out).train)
            L.append(f"| {spec.label} | {steps if steps is not None else '-'} | {f'{wall:.0f}' if wall else '-'} | {sps} | "
                     f"{meta.get('finished', '-')} | {stop} |")
        return L + [""]

    def stored_compute(self) -> str:
        """Training and evaluation seconds summed over every run and cell in ``out`` (all invocations)."""
        n_runs, train_s = stored_train_seconds(self.exp, self.out)
        n_cells, eval_s = self.cells.stored_eval_seconds()
        return (f"Compute stored in this folder over all invocations: {n_runs} training runs, {train_s:.0f} s; "
                f"{n_cells} evaluated cells, {eval_s:.0f} s (oracle references and paper values not counted).")

    def preset_section(self, preset: str, r: dict) -> list[str]:
        exp = self.exp
        pols = policies(exp)
        n = r["figs"]["ref"]
        L = [f"## {preset}", ""]
        for mk in ("D_dB", "M_dB", "M_refined_dB"):
            L += [f"### {METRIC_LABELS[mk]} by policy and wind type (mean over speeds {', '.join(f'{v:g}' for v in exp.speeds)} m/s)", "",
                  "| policy | " + " | ".join(exp.winds) + " | all |", "|---" * (len(exp.winds) + 2) + "|"]
            for p in pols:
                L.append(f"| {label(p)} | " + " | ".join(format_estimate(r["by_wind"][(p, w)][mk]) for w in exp.winds)
                         + f" | {format_estimate(r['overall'][p][mk])} |")
            L += ["", metric_notes([mk]), ""]
        L += [f"### Overall ({len(exp.winds)} wind types x {len(exp.speeds)} speeds)", "",
              "| policy | seeds | " + " | ".join(METRIC_LABELS[k] for k in METRICS) + " |", "|---" * (len(METRICS) + 2) + "|"]
        for p in pols:
            o = r["overall"][p]
            ns = o["D_dB"].n_seeds
            L.append(f"| {label(p)} | {ns if p in exp.algos else '- (fixed)'} | "
                     + " | ".join(format_estimate(o[k], _digits(k)) for k in METRICS) + " |")
        L += ["", metric_notes(METRICS), "",
              f"Episodes per cell: {exp.episodes} ({exp.refined_episodes} with refined / held-out M).", ""]
        figs = r["figs"]
        if "training" in figs:
            L += [f"![training curves {preset}]({self.rel(figs['training'])})", ""]
        L += [f"![D against M {preset}]({self.rel(figs['d_vs_m'])})", "",
              f"![D and M against speed {preset}]({self.rel(figs['speed'])})", "",
              f"Every policy against wind speed: [{self.rel(figs['speed_all'])}]({self.rel(figs['speed_all'])}).", "",
              f"Beam around the BS in one evaluation episode ({n.wind} at {n.speed:g} m/s, seed {exp.eval_seed}, env 0), before "
              "the wind, degraded with the static weights at the last step, and after recovery by the learned policy with "
              f"the highest overall D ({label(figs['best']) if figs['best'] else 'none'}) and by the oracle:", "",
              f"![beam {preset}]({self.rel(figs['beam'])})", "", f"![displacement {preset}]({self.rel(figs['displacement'])})", ""]
        return L

    def mappo_vs_ppo_la(self, res: dict) -> list[str]:
        exp = self.exp
        cols = [p for p in ("mappo", "ppo_la", "phase_rule", "oracle", "static") if p in policies(exp)]
        if not ({"mappo", "ppo_la"} & set(cols)):
            return []
        learned = [c for c in cols if c in ("mappo", "ppo_la")]
        L = ["## Decentralised MAPPO vs centralised PPO-LA vs the oracle", "",
             "MAPPO: each UAV's weight from its own local observation (shared actor); PPO-LA: one centralised LSTM actor "
             "on the global state; oracle: per-step amplitude optimum with full knowledge (the ceiling of amplitude-only "
             "control); phase_rule: the local rule w_i = max(0, cos delta_i); static: no recovery. D in dB (higher is "
             "better) and recovery fraction (0 = static, 1 = oracle; higher is better), mean over speeds.", "",
             "| N | wind | " + " | ".join(f"D {label(c)} (dB)" for c in cols) + " | "
             + " | ".join(f"recovery {label(c)}" for c in learned) + " |",
             "|---" * (2 + len(cols) + len(learned)) + "|"]
        for p in exp.presets:
            n = n_uavs_of(p)
            for w in exp.winds + ["all"]:
                get = (lambda c: res[p]["overall"][c]) if w == "all" else (lambda c: res[p]["by_wind"][(c, w)])
                L.append(f"| {n} | {w} | " + " | ".join(format_estimate(get(c)["D_dB"]) for c in cols) + " | "
                         + " | ".join(format_estimate(get(c)["recovery_fraction"], 3) for c in learned) + " |")
        return L + [""]

    def generalisation_section(self, gen: dict) -> list[str]:
        exp = self.exp
        if not gen:
            return []
        L = ["## Generalisation", "",
             f"Reference scenario: every evaluated wind type at {exp.ref_speed:g} m/s (cross-size, cross-wind); "
             f"{exp.ref_wind} at {exp.ref_speed:g} m/s (noise). D in dB, higher is better.", ""]
        if "cross_size" in gen:
            L += ["### Cross-size: MAPPO trained on one swarm size, run on another", "",
                  "MAPPO's actor maps one UAV's local observation (no agent id: the same length for any N) to its weight, "
                  "so the same parameters can fly any swarm size. Native rows (trained = evaluated) are the main grid's cells.", "",
                  "| policy | trained on | evaluated on | " + " | ".join(f"D {w} (dB)" for w in exp.winds) + " | D all (dB) |",
                  "|---" * (len(exp.winds) + 4) + "|"]
            for (a, tp, ep), row in gen["cross_size"].items():
                L.append(f"| {label(a)} | {tp or '-'} | {ep} | " + " | ".join(format_estimate(row[w]["D_dB"]) for w in exp.winds)
                         + f" | {format_estimate(row['all']['D_dB'])} |")
            L.append("")
        if "cross_wind" in gen:
            cw = exp.cross_wind
            L += ["### Cross-wind: MAPPO trained on a single wind type, run on every wind type", "",
                  f"Same budget and hyperparameters as the main MAPPO runs; seeds {', '.join(map(str, cw['seeds']))}. "
                  "'train_env wind' is the main run (trained on the experiment's training wind).", "",
                  "| N | trained on | " + " | ".join(f"D {w} (dB)" for w in exp.winds) + " | D all (dB) |",
                  "|---" * (len(exp.winds) + 3) + "|"]
            for (p, tw), row in gen["cross_wind"].items():
                L.append(f"| {n_uavs_of(p)} | {tw or 'train_env wind (' + str(exp.train_env.get('wind', 'preset')) + ')'} | "
                         + " | ".join(format_estimate(row[w]["D_dB"]) for w in exp.winds) + f" | {format_estimate(row['all']['D_dB'])} |")
            L.append("")
        if "noise" in gen:
            L += [f"### Noise robustness ({exp.ref_wind} at {exp.ref_speed:g} m/s)", "",
                  "position_noise: std (m) of each UAV's own position estimate (at 0.1 m wavelength 1 cm is 0.63 rad of "
                  "phase); wind_speed_noise: std (m/s) of the shared wind-speed estimate. The policies were trained without "
                  "noise. Each entry: D (dB, higher is better) / reward (higher is better).", ""]
            for p in exp.presets:
                scs = exp.noise_scenarios(p)
                cfgs = [exp.eval_env_config(s) for s in scs]
                hdr = [f"pos {c.position_noise:g} m, wind {c.wind_speed_noise:g} m/s" for c in cfgs]
                L += [f"{p}:", "", "| policy | " + " | ".join(hdr) + " |", "|---" * (len(hdr) + 1) + "|"]
                for name in exp.noise_policies:
                    L.append(f"| {label(name)} | " + " | ".join(
                        f"{format_estimate(gen['noise'][(p, name, s)]['D_dB'])} / "
                        f"{format_estimate(gen['noise'][(p, name, s)]['reward'])}" for s in scs) + " |")
                L.append("")
        return L

    def paper_section(self, paper: dict) -> list[str]:
        exp = self.exp
        L = ["## The paper's values beside ours", ""]
        if not any(paper.values()):
            return L + ["Not measured (paper_values.swarms is 0).", ""]
        L += [f"Measured on {exp.paper_swarms} random paper-geometry swarms (seed {exp.paper_seed}) in their initial "
              "calibrated state (t = 0: phases steered to the BS, the amplitude optimum as weights). 'Paper's way': "
              "directivity normalised by the upper hemisphere and M on a 1-degree theta-phi grid; 'exact': the "
              f"closed-form sphere directivity and M with `{exp.refined().describe()}`. Mean ± 95% CI over swarms; "
              "D higher is better, M lower is better (M > 0 dB: a sidelobe stronger than the beam toward the BS).", "",
              "| N | quantity | paper | ours, paper's way | ours, exact | ours, the preset's training sampler |",
              "|---|---|---|---|---|---|"]
        for p in exp.presets:
            d = paper.get(p)
            if not d:
                continue
            n, v = d["n_uavs"], d["values"]
            mc = lambda k: format_estimate(estimate_of(v[k]))
            rep = PAPER_REPORTED.get(n, {})
            L.append(f"| {n} | D (dB) | {rep.get('D_dB', 'n/a')} | {mc('D_hemisphere_dB')} | {mc('D_sphere_dB')} | - |")
            L.append(f"| {n} | M (dB) | {rep.get('M_dB', 'n/a')} | {mc('M_grid1_dB')} | {mc('M_refined_dB')} | "
                     f"{mc('M_train_sampler_dB')} ({d.get('train_sampler', '')}) |")
        L += ["", f"Why the numbers differ (the hemisphere normalisation adds 3.01 dB to D; a coarse angular search misses "
                  f"the highest sidelobes and reads M low): {MODEL_SECTION_9}.", ""]
        return L

    def header(self, command: str, times: RunTimes) -> list[str]:
        exp, cells = self.exp, self.cells
        wind_params = "; ".join(f"{w}: `{json.dumps(exp.wind_params_for(w))}`" for w in exp.winds if exp.wind_params_for(w))
        return [f"# Comparison: {exp.name}", "",
                provenance(command, exp.torch_threads) + f" Wall time of this invocation {times.wall_seconds:.0f} s "
                f"(training {times.train_seconds:.0f} s, {cells.evaluated} cells evaluated in {cells.eval_seconds:.0f} s, "
                f"{cells.reused} cells reused from the cache). {self.stored_compute()} The experiment config is in "
                "`experiment.yaml` beside this file.", "",
                "Setup: learned policies " + (", ".join(label(a) for a in exp.algos) or "none") +
                f", trained once per swarm size and seed (seeds {', '.join(map(str, exp.seeds))}) on the training env "
                f"`{json.dumps(plain_yaml(exp.train_env))}`; fixed policies " + (", ".join(exp.fixed_policies) or "none") +
                f". Evaluation: every policy on the same {exp.episodes} held-out episodes (seed {exp.eval_seed}) per scenario; "
                f"scenarios = wind types {', '.join(exp.winds)} x mean speeds {', '.join(f'{v:g}' for v in exp.speeds)} m/s; "
                "deterministic actions" + (f"; wind parameters {wind_params}" if wind_params else "") +
                ". D is the exact sphere directivity; M train sampler is the training env's sampler, M refined "
                f"`{exp.refined().describe()}`, M held-out a randomly rotated 4096-point Fibonacci set. "
                "Recovery fraction = (D - D_static) / (D_oracle - D_static) of a cell's mean dB values (n/a where the "
                f"oracle gains less than {MIN_GAP_DB:g} dB over static: nothing to recover). Definitions: docs/model.md.",
                "", self.stats_note(), ""]


def write_report(exp: Experiment, out: Path, cells: CellCache, times: RunTimes, command: str,
                 log: Callable[[str], None] = print, progress: bool = False) -> Path:
    """Draw every figure and write ``<out>/report.md`` from stored runs and cells; returns its path.
    ``command``: the command line named in the provenance header."""
    rep = ComparisonReport(exp, out, cells)
    res = {}
    with progress_bar(len(exp.presets) + 1, "report", progress) as bar:
        for p in exp.presets:
            res[p] = preset_tables(exp, cells, p)
            res[p]["figs"] = rep.preset_figures(p, res[p])
            bar.update()
        gen = generalisation_tables(exp, cells)
        paper = {p: cached_paper_values(exp, p, out) for p in exp.presets}
        L = rep.header(command, times)
        L += rep.training_table()
        for p in exp.presets:
            L += rep.preset_section(p, res[p])
        L += rep.mappo_vs_ppo_la(res)
        L += rep.generalisation_section(gen)
        L += rep.paper_section(paper)
        L += ["## Figures", ""]
        for p in exp.presets:
            for k, title in (("training", "training curves"), ("d_vs_m", "D against M"),
                             ("speed", "D and M against wind speed (headline policies)"),
                             ("speed_all", "D and M against wind speed (every policy)"),
                             ("beam", "beam before / degraded / recovered"), ("displacement", "swarm displacement")):
                f = res[p]["figs"].get(k)
                if f:
                    L.append(f"- {p}, {title}: [{rep.rel(f)}]({rep.rel(f)})")
        L.append("")
        path = Path(out) / "report.md"
        atomic_write_text(path, "\n".join(L) + "\n")
        bar.update()
    return path
