"""The comparison's ``report.md`` and figures, written from an experiment's stored runs and cells.

Everything here reads: the runs (``experiments.runs``), the cell cache (``CellCache.get``, which never
evaluates) and the measured paper values. :func:`write_report` draws the figures and writes the page.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Callable

from ..algos.policies import POLICY_NAMES
from ..evaluate import MIN_GAP_DB, mean_ci
from ..experiments.cells import CellCache
from ..experiments.paper_values import PAPER_REPORTED, cached_paper_values
from ..experiments.plan import policies, sources
from ..experiments.runner import RunTimes, progress_bar
from ..experiments.runs import plain_yaml, run_meta, stop_reason, stored_train_seconds
from ..experiments.spec import EXACT, PHASOR_POLICIES, VARIANT_TRAIN_ONLY_KEYS, Experiment, Scenario, n_uavs_of
from ..experiments.stats import CEILING_KEY, METRICS, OFF_KEY, MetricEstimate, estimate_of
from ..experiments.tables import (best_learned, difference, generalisation_tables, is_centralised, preset_tables,
                                  setting_changes, variant_pairs)
from ..experiments.traces import episode_trace
from ..runio import atomic_write_text, read_progress
from . import figures, sweeps
from .figures import label
from .plots import training_curves_figure
from .text import format_mean_ci, metric_notes, provenance

# table column headers: the quantity, its unit and which way is better
METRIC_LABELS = {"D_dB": "D (dB, higher better)", "M_dB": "M train sampler (dB, lower better)",
                 "M_refined_dB": "M refined (dB, lower better)", "M_heldout_dB": "M held-out (dB, lower better)",
                 "reward": "reward (higher better)", "recovery_fraction": "recovery fraction (0-1, higher better)",
                 "recovery_vs_ceiling": "recovery vs clairvoyant (0-1, higher better)",
                 "separation_violations": "separation violations / episode (lower better)",
                 "off_fraction": "UAVs switched off (share)",
                 "latency_ms_per_decision": "latency (ms / decision, lower better)"}
MODEL_SECTION_9 = "docs/model.md, section 9 (The paper's reported numbers vs ours)"
# units of the generalisation.noise keys (spec.NOISE_SWEEP_KEYS)
NOISE_UNITS = {"position_noise": "m", "wind_speed_noise": "m/s", "position_bias_sigma": "m", "velocity_noise": "m/s",
               "wind_speed_bias_sigma": "m/s", "obs_delay_steps": "steps"}


def format_estimate(est: MetricEstimate, digits: int = 2) -> str:
    """``mean ± CI`` of an estimate, ``†`` when the CI is over evaluation episodes (one seed), ``n/a`` when empty."""
    if est.n_seeds == 0:
        return "n/a"
    return format_mean_ci(est.mean, est.ci, digits, "†" if est.basis == "episodes" else "")


def _digits(metric: str) -> int:
    return 3 if metric in ("latency_ms_per_decision", "recovery_fraction", "recovery_vs_ceiling") else 2


#: the every-policy speed figures: file stem -> what they show
SPEED_FIGURES = {"speed_all": "the learned policies and the references", "speed_fixed": "the fixed policies"}
#: what a changed setting is about, for the variant comparisons (EnvConfig / PPOConfig field names)
SETTING_MEANINGS = {"env.shared": "what the one shared number carries",
                    "train.recurrent": "what memory (the LSTM) buys",
                    "train.wind_input": "whether the actor uses the shared wind estimate",
                    "train.actor": "the form of the centralised actor",
                    "train.total_env_steps": "the training budget (env steps)",
                    "env.motion": "the motion model the policy is trained under",
                    "env.displacement_frame": "the frame of the displacement and velocity inputs",
                    "env.phase_frame": "the frame of the UAV's own phase inputs"}
#: the roles of the policies, in the order the comparison tables list them
KINDS = ("decentralised, learned", "centralised, learned", "decentralised rule", "no recovery",
         "reference (knows the true state)")


def policy_kind(exp: Experiment, name: str) -> str:
    """The role of a policy in the comparison: one of :data:`KINDS`."""
    if exp.algo_of(name) is not None:
        return KINDS[1] if is_centralised(exp, name) else KINDS[0]
    if name == "static":
        return KINDS[3]
    cls = POLICY_NAMES.get(name)
    return KINDS[2] if cls is not None and cls.decentralised else KINDS[4]


def by_kind(exp: Experiment, names: list) -> list:
    """``names`` ordered by :func:`policy_kind` (stable within a kind)."""
    return sorted(names, key=lambda n: KINDS.index(policy_kind(exp, n)))


def setting_of(preset: str) -> str:
    """The problem setting of a preset: its name without the trailing ``-<N>`` swarm size (paper-8 -> paper)."""
    head, _, tail = preset.rpartition("-")
    return head if head and tail.isdigit() and int(tail) == n_uavs_of(preset) else preset


def config_stems(config: dict) -> str:
    """A variant's base configs {preset: file stem} in short: ``<stem>-<preset>`` when each preset has its own
    file of one stem, else each file with the presets that use it."""
    heads = {stem[: -len(p) - 1] if stem.endswith(f"-{p}") else None for p, stem in config.items()}
    if len(heads) == 1 and None not in heads:
        return f"{heads.pop()}-<preset>"
    by_stem: dict = {}
    for p, stem in config.items():
        by_stem.setdefault(stem, []).append(p)
    return " / ".join(f"{stem} ({', '.join(ps)})" for stem, ps in by_stem.items())


def anchor(*parts) -> str:
    """An HTML anchor id from ``parts`` (letters, digits and '-')."""
    return "-".join(str(p) for p in parts if p).lower().replace(" ", "-").replace(".", "-").replace("_", "-")


def _value(v) -> str:
    """A setting's value as it reads in a YAML file (true / false, numbers with %g)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    return f"{v:g}" if isinstance(v, float) else str(v)


class ComparisonReport:
    """Figures and markdown of one experiment's output folder."""

    def __init__(self, exp: Experiment, out: Path, cells: CellCache):
        self.exp, self.out, self.cells = exp, Path(out), cells
        self.fig_dir = self.out / "figures"
        self.sweep_figs: list = []  # (preset, title, path) of the generalisation sweeps' figures

    def rel(self, p: Path) -> str:
        return os.path.relpath(p, self.out)

    # ------------------------------------------------------------------ figures
    def tag(self, preset: str, motion) -> str:
        """File-name tag of a preset's figures under a Scenario motion field (the preset alone for the base motion)."""
        return preset if motion is None else f"{preset}_{motion}"

    def motion_name(self, preset: str, motion) -> str:
        return self.exp.base_motion(preset) if motion is None else motion

    def preset_figures(self, preset: str, tables: dict, motion=None) -> dict:
        """Draw the figures of ``preset`` under ``motion``; returns {kind: path} plus "best" (learned policy
        traced) and "ref"."""
        exp = self.exp
        self.fig_dir.mkdir(parents=True, exist_ok=True)
        pols = policies(exp, preset)
        tag = self.tag(preset, motion)
        figs = {}
        learned = [a for a in exp.learned() if exp.on_preset(a, preset)]
        if learned and motion is None:  # training does not depend on the evaluation motion
            curves = {label(a): [read_progress(self.out / "runs" / src.label) for src in sources(exp, a, preset).values()]
                      for a in learned}
            figs["no_curves"] = [a for a in learned if not any(curves[label(a)])]
            curves = {a: rows for a, rows in curves.items() if any(rows)}
            f = self.fig_dir / f"training_curves_{preset}.png"
            if curves and training_curves_figure(
                    curves, f, f"Training curves, {preset}: bold, the mean over seeds of each run's rolling mean; thin, "
                    "each seed's rolling mean; training-time (stochastic) actions on the training wind (randomised "
                    "per episode)", seed_mean=True):
                figs["training"] = f
        where = preset if motion is None and not exp.motions else f"{preset}, motion {self.motion_name(preset, motion)}"
        f = self.fig_dir / f"d_vs_m_{tag}.png"
        figures.d_vs_m(tables["by_wind"], by_kind(exp, pols), exp.winds, where, f,
                       groups=[by_kind(exp, learned), by_kind(exp, [q for q in pols if q not in learned])])
        figs["d_vs_m"] = f
        head = figures.headline_policies(tables["overall"], learned, exp.fixed_policies)
        f = self.fig_dir / f"speed_{tag}.png"
        figures.d_m_vs_speed(tables["by_ws"], head, exp.winds, exp.speeds, where, f,
                             title=f"D and M against wind speed, {where}: the best learned policy, the best hand-made "
                                   "policy and the references (error bars: 95% CI)", names=figures.headline_names(head))
        figs["speed"] = f
        # every policy, in two figures of at most about ten series: the learned ones (with the references), the
        # fixed ones
        refs = [r for r in figures.REFERENCES if r in pols]
        groups = [("speed_all", by_kind(exp, learned) + refs, SPEED_FIGURES["speed_all"]),
                  ("speed_fixed", by_kind(exp, [q for q in pols if q not in learned]), SPEED_FIGURES["speed_fixed"])]
        for stem, names, what in groups:
            if not names or (stem == "speed_all" and not learned):
                continue
            f = self.fig_dir / f"{stem}_{tag}.png"
            figures.d_m_vs_speed(tables["by_ws"], names, exp.winds, exp.speeds, where, f,
                                 title=f"D and M against wind speed, {where}: {what} (error bars: 95% CI, over seeds "
                                       "where there are several)")
            figs.setdefault(stem, []).append(f)
        figs.update(self.episode_figures(preset, tables["overall"], motion))
        return figs

    def episode_figures(self, preset: str, overall: dict, motion=None) -> dict:
        exp = self.exp
        sc = Scenario(preset, exp.ref_wind, exp.ref_speed, motion=motion)
        cfg = exp.eval_env_config(sc)
        best = best_learned(exp, overall)
        traces = {"static": episode_trace(self.cells.policy("static"), cfg, exp.eval_seed)}
        if best is not None:
            seed, src = next(iter(sources(exp, best, preset).items()))
            traces[f"{label(best)} (seed {seed})"] = episode_trace(self.cells.policy(src), exp.eval_env_config(sc, best),
                                                                  exp.eval_seed)
        traces["oracle"] = episode_trace(self.cells.policy("oracle"), cfg, exp.eval_seed)
        tag = self.tag(preset, motion)
        f1, f2 = self.fig_dir / f"beam_{tag}.png", self.fig_dir / f"displacement_{tag}.png"
        figures.beam(traces, cfg, preset, f1)
        figures.displacement(traces["static"], cfg, preset, f2)
        return {"beam": f1, "displacement": f2, "best": best, "ref": sc}

    # ------------------------------------------------------------------ text
    def stats_note(self) -> str:
        exp = self.exp
        seeds = (f"the {len(exp.seeds)} training seeds ({', '.join(map(str, exp.seeds))}; " if not exp.variants else
                 "the training seeds (their count: the seeds column; the seeds of each variant and preset: "
                 "experiment.yaml; ")
        return (f"± is the 95% confidence interval over {seeds}"
                f"Student t on the per-seed means, each the mean of {exp.episodes} "
                f"evaluation episodes per scenario). † marks values whose CI is over evaluation episodes instead "
                f"(pooled over the scenarios of the cell): the fixed policies, which do not depend on a training "
                f"seed, and learned ones when there is a single seed. M refined and M held-out are measured on the "
                + (f"first {exp.refined_episodes} episodes" if exp.refined_episodes != 1 else "first episode")
                + " of each cell at the last step only.")

    def training_table(self) -> list[str]:
        runs = self.exp.runs()
        if not runs:
            return []
        L = ['<a id="training-runs"></a>', "", "## Every training run", "",
             "| run | env steps | wall time (s) | env steps / s | finished | stopped by |",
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

    def section_title(self, preset: str, motion=None) -> str:
        return preset + (f", motion {self.motion_name(preset, motion)}" if self.exp.motions else "")

    def section_anchor(self, preset: str, motion=None) -> str:
        return anchor(preset, self.motion_name(preset, motion) if self.exp.motions else None)

    def preset_section(self, preset: str, r: dict, motion=None) -> list[str]:
        """The tables and figures of one preset under one motion: the overall table first (every metric with
        its 95% CI, seed and episode counts), then D and M by wind type."""
        exp = self.exp
        pols = by_kind(exp, policies(exp, preset))
        n = r["figs"]["ref"]
        n_cells = len(exp.grid(preset, motion))
        L = [f'<a id="{self.section_anchor(preset, motion)}"></a>', "", f"## {self.section_title(preset, motion)}", ""]
        keys = list(METRICS)
        if any(CEILING_KEY in r["overall"][p] for p in pols):
            keys.insert(keys.index("recovery_fraction") + 1, CEILING_KEY)
        if any(OFF_KEY in r["overall"][p] for p in pols):  # cells evaluated since the share was measured
            keys.insert(keys.index("separation_violations"), OFF_KEY)
        L += [f"### Overall, {self.section_title(preset, motion)} ({len(exp.winds)} wind types x {len(exp.speeds)} speeds)", "",
              "| policy | seeds | episodes per seed (refined) | " + " | ".join(METRIC_LABELS[k] for k in keys) + " |",
              "|---" * (len(keys) + 3) + "|"]
        for p in pols:
            o = r["overall"][p]
            ns = o["D_dB"].n_seeds
            L.append(f"| {label(p)} | {ns if p in exp.learned() else '- (fixed)'} | "
                     f"{exp.episodes * n_cells} ({exp.refined_episodes * n_cells}) | "
                     + " | ".join(format_estimate(o[k], _digits(k)) if k in o else "n/a" for k in keys) + " |")
        L += ["", metric_notes(keys), "",
              f"Episodes per cell (one wind type at one speed): {exp.episodes} ({exp.refined_episodes} with refined / "
              f"held-out M); {n_cells} cells per seed.", ""]
        for mk in ("D_dB", "M_dB"):
            L += [f"### {METRIC_LABELS[mk]} by policy and wind type (mean over speeds {', '.join(f'{v:g}' for v in exp.speeds)} m/s)", "",
                  "| policy | " + " | ".join(exp.winds) + " | all |", "|---" * (len(exp.winds) + 2) + "|"]
            for p in pols:
                L.append(f"| {label(p)} | " + " | ".join(format_estimate(r["by_wind"][(p, w)][mk]) for w in exp.winds)
                         + f" | {format_estimate(r['overall'][p][mk])} |")
            L += [""]
        figs = r["figs"]
        if "training" in figs:
            L += [f"![training curves {preset}]({self.rel(figs['training'])})", ""]
        if figs.get("no_curves"):
            L += [f"No training curve for {', '.join(label(a) for a in figs['no_curves'])}: their runs have no "
                  "progress rows (runs shorter than their first logged row; TensorBoard logs are in `runs/<run>/tb`).",
                  ""]
        L += [f"![D against M {preset}]({self.rel(figs['d_vs_m'])})", "",
              f"![D and M against speed {preset}]({self.rel(figs['speed'])})", "",
              "Every policy against wind speed: " + ", ".join(
                  f"{SPEED_FIGURES[k]} [{self.rel(f)}]({self.rel(f)})" for k in SPEED_FIGURES for f in figs.get(k, []))
              + ".", "",
              f"Beam around the BS in one evaluation episode ({n.wind} at {n.speed:g} m/s, seed {exp.eval_seed}, env 0), before "
              "the wind, degraded with the static weights at the last step, and after recovery by the learned policy with "
              f"the highest overall D ({label(figs['best']) if figs['best'] else 'none'}) and by the oracle:", "",
              f"![beam {preset}]({self.rel(figs['beam'])})", "", f"![displacement {preset}]({self.rel(figs['displacement'])})", "",
              "[Back to the contents](#contents)", ""]
        return L

    def contents(self, res: dict, gen: dict) -> list[str]:
        """The table of contents: every section, and a setting x size x motion grid of links to the per-preset
        sections."""
        exp = self.exp
        L = ['<a id="contents"></a>', "", "## Contents", "",
             "- [Policies compared](#policies)", "- [Training budgets (which learners are undertrained)](#training-budgets)",
             "- Results per setting, swarm size and motion (overall table, D and M by wind type, figures):", ""]
        motions = list(dict.fromkeys(self.motion_name(p, m) for (p, m) in res))
        L += ["  | setting | N | " + " | ".join(motions) + " |", "  " + "|---" * (len(motions) + 2) + "|"]
        for p in exp.presets:
            links = {self.motion_name(p, m): f"[{self.section_title(p, m)}](#{self.section_anchor(p, m)})"
                     for (q, m) in res if q == p}
            L.append(f"  | {setting_of(p)} | {n_uavs_of(p)} | " + " | ".join(links.get(m, "-") for m in motions) + " |")
        L += ["", "- [Decentralised vs centralised, per setting](#decentralised-vs-centralised)"]
        if variant_pairs(exp):
            L.append("- [What each variant changes (shared number, memory, wind estimate, ...)](#variants)")
        if gen:
            parts = [t for k, t in (("cross_size", "cross-size"), ("cross_wind", "cross-wind"), ("noise", "noise"),
                                    ("consensus", "consensus rounds")) if k in gen]
            L.append("- [Generalisation](#generalisation): " + ", ".join(
                f"[{t}](#{anchor(t)})" for t in parts))
        L += ["- [The paper's values beside ours](#paper-values)", "- [Every training run](#training-runs)",
              "- [Figures](#figures)", ""]
        return L

    def policies_section(self) -> list[str]:
        """What each compared policy is: its role, algorithm and settings, and where it runs."""
        exp = self.exp
        L = ['<a id="policies"></a>', "", "## Policies compared", "",
             "Decentralised: each UAV's weight from its own local observation (and what the swarm shares); centralised: "
             "one actor on the global state; references know the true state (the ceilings of amplitude-only control, "
             "not deployable).", "", "| policy | kind | what it is | presets (seeds) |", "|---|---|---|---|"]
        for n in by_kind(exp, policies(exp)):
            where = ", ".join(f"{p} ({len(exp.seeds_of(n, p))})" if n in exp.learned() else p
                              for p in exp.presets if exp.on_preset(n, p))
            if n in exp.variants:
                v = exp.variants[n]
                shared_env = {k: x for k, x in v.env.items() if k not in VARIANT_TRAIN_ONLY_KEYS}
                train_env = {k: x for k, x in v.env.items() if k in VARIANT_TRAIN_ONLY_KEYS}
                what = f"{label(v.algo)}; base config {config_stems(v.config)}" + (
                    f"; env {json.dumps(plain_yaml(shared_env))}" if shared_env else "") + (
                    f"; training env only {json.dumps(plain_yaml(train_env))}" if train_env else "")
                extra = {k: x for k, x in v.train.items() if k not in ("total_env_steps", "max_wall_time_s")}
                if extra:
                    what += f"; train {json.dumps(plain_yaml(extra))}"
            elif n in exp.algos:
                what = f"{label(n)}; base config {n}-<preset>"
            else:
                what = " ".join((POLICY_NAMES[n].__doc__ or n).split()).split(". ")[0].rstrip(".")
                what = what.replace("|", "/")
            L.append(f"| {label(n)} | {policy_kind(exp, n)} | {what} | {where} |")
        return L + ["", "Budgets: [Training budgets](#training-budgets).", ""]

    def budget_section(self) -> list[str]:
        """Each learned policy's training budget per preset beside its shipped config's, and how its runs stopped."""
        exp = self.exp
        if not exp.learned():
            return []
        L = ['<a id="training-budgets"></a>', "", "## Training budgets (which learners are undertrained)", "",
             "Per policy and preset: env steps per run as configured by this experiment, of the budget of the shipped "
             "training config the run starts from (`configs/<stem>.yaml`, train.total_env_steps; the stems are in "
             "[Policies compared](#policies)), their ratio (below 1: trained for less than that config intends), the "
             "seeds, and the mean wall time per run. Stopped by: how many runs reached the env-step budget or the "
             "wall-time cap (a run stopped by the cap is not reproducible). Per-run rows: "
             "[Every training run](#training-runs).", "",
             "| policy | " + " | ".join(exp.presets) + " | stopped by |", "|---" * (len(exp.presets) + 2) + "|"]
        for n in exp.learned():
            algo = exp.algo_of(n)
            entries, stops = [], {}
            for p in exp.presets:
                seeds = exp.seeds_of(n, p)
                if not seeds:
                    entries.append("-")
                    continue
                specs = [exp.run_spec(n, p, s) for s in seeds]
                budget = exp.train_config(specs[0], self.out).train
                stem = exp.variants[n].config[p] if n in exp.variants else f"{algo}-{p}"
                shipped = (exp.base_config(algo, p, stem).get("train") or {}).get("total_env_steps")
                total = budget.get("total_env_steps")
                metas = [run_meta(self.out / "runs" / sp.label) for sp in specs]
                for m in metas:
                    if m:
                        r = stop_reason(m, budget)
                        r = ("env-step budget" if r.startswith("env-step budget") else
                             "wall-time cap (not reproducible)" if r.startswith("wall-time cap") else r)
                        stops[r] = stops.get(r, 0) + 1
                walls = [m["wall_time_s"] for m in metas if m.get("wall_time_s")]
                done = sum(bool(m.get("finished")) for m in metas)
                e = f"{total if total is not None else '-'}"
                if shipped:
                    e += f" of {shipped}" + (f" ({total / shipped:.2g})" if total else "")
                e += f"; {len(seeds)} seed{'s' if len(seeds) > 1 else ''}"
                if done < len(seeds):
                    e += f", {done} finished"
                if walls:
                    e += f"; {sum(walls) / len(walls):.0f} s"
                entries.append(e)
            stopped = "; ".join(f"{k}: {v}" for k, v in stops.items()) or "-"
            L.append(f"| {label(n)} | " + " | ".join(entries) + f" | {stopped} |")
        return L + [""]

    def settings_section(self, res: dict) -> list[str]:
        """Per setting (the presets that differ only in N): every policy's overall D and recovery fractions per
        swarm size and motion, grouped by kind (decentralised / centralised learners, rules, references)."""
        exp = self.exp
        groups: dict = {}
        for p in exp.presets:
            groups.setdefault(setting_of(p), []).append(p)
        L = ['<a id="decentralised-vs-centralised"></a>', "", "## Decentralised vs centralised, per setting", "",
             "Overall values (mean over the wind types and speeds) of each policy, grouped by kind; the same numbers "
             "as the per-preset overall tables, side by side across swarm sizes and motions. Recovery fraction: "
             "0 = static, 1 = the oracle; recovery vs clairvoyant: 1 = the clairvoyant ceiling (where it is "
             "evaluated). n/a: not compared there.", ""]
        for setting, presets in groups.items():
            cols = [(p, m) for p in presets for m in exp.eval_motions(p) if (p, m) in res]
            names = by_kind(exp, [n for n in policies(exp) if any(exp.on_preset(n, p) for p in presets)])
            L += self.best_of_kinds(setting, cols, res)
            metrics = ["D_dB", "recovery_fraction"] + (
                [CEILING_KEY] if any(CEILING_KEY in o for c in cols for o in res[c]["overall"].values()) else [])
            for mk in metrics:
                L += [f"### {setting}: {METRIC_LABELS[mk]}", "",
                      "| policy | kind | " + " | ".join(self.section_title(p, m) for p, m in cols) + " |",
                      "|---" * (len(cols) + 2) + "|"]
                for n in names:
                    vals = []
                    for c in cols:
                        o = res[c]["overall"].get(n)
                        vals.append(format_estimate(o[mk], _digits(mk)) if o and mk in o else "n/a")
                    L.append(f"| {label(n)} | {policy_kind(exp, n)} | " + " | ".join(vals) + " |")
                L.append("")
        return L + [metric_notes(["D_dB", "recovery_fraction", CEILING_KEY]), ""]

    def best_of_kinds(self, setting: str, cols: list, res: dict) -> list[str]:
        """Per preset and motion of a setting: the decentralised and the centralised learner with the highest
        overall D, and their difference with its 95% CI (:func:`experiments.tables.difference`)."""
        exp = self.exp
        rows = []
        for p, m in cols:
            ov = res[(p, m)]["overall"]
            best = {}
            for kind in KINDS[:2]:
                names = [n for n in exp.learned() if n in ov and policy_kind(exp, n) == kind
                         and math.isfinite(ov[n]["D_dB"].mean)]
                best[kind] = max(names, key=lambda n: ov[n]["D_dB"].mean) if names else None
            dec, cen = best[KINDS[0]], best[KINDS[1]]
            if dec is None or cen is None:
                continue
            d = difference(self.cells, sources(exp, cen, p), sources(exp, dec, p), exp.grid(p, m))
            rows.append(f"| {self.section_title(p, m)} | {label(dec)}: {format_estimate(ov[dec]['D_dB'])} | "
                        f"{label(cen)}: {format_estimate(ov[cen]['D_dB'])} | {format_estimate(d)} |")
        if not rows:
            return []
        return [f"### {setting}: the best decentralised learner vs the best centralised one", "",
                "The learner of each kind with the highest overall D (chosen on these same episodes, which "
                "favours each best value a little); Δ = decentralised - centralised, ± the 95% CI of the difference "
                "(Welch's t over the per-seed means; † one seed each, paired over the episodes).", "",
                "| preset, motion | best decentralised, D (dB) | best centralised, D (dB) | ΔD (dB) |",
                "|---|---|---|---|"] + rows + [""]

    def progress_at(self, name: str, preset: str, steps: float, key: str, last: int = 10) -> MetricEstimate:
        """Mean and 95% CI over a learned policy's seeds on ``preset`` of each run's mean ``key`` over its last
        ``last`` progress rows at or below ``steps`` env steps (training-time values; basis ``seeds``, or
        ``none`` where no run has such rows)."""
        vals = []
        for src in sources(self.exp, name, preset).values():
            rows = [r for r in read_progress(self.out / "runs" / src.label) if r.get("env_steps", math.inf) <= steps]
            ys = [r.get(key, math.nan) for r in rows[-last:]]
            ys = [y for y in ys if math.isfinite(y)]
            if ys:
                vals.append(sum(ys) / len(ys))
        if not vals:
            return MetricEstimate(math.nan, math.nan, 0, "none")
        m, ci = mean_ci(vals)
        return MetricEstimate(m, ci, len(vals), "seeds")

    def equal_budget_lines(self, base: str, other: str, presets: list) -> list[str]:
        """At the shorter of two policies' budgets: their training-time reward and D from the progress rows
        (what the same env steps bought), one sentence per preset where both have progress rows."""
        exp, L = self.exp, []
        for p in presets:
            steps = [exp.train_config(exp.run_spec(n, p, exp.seeds_of(n, p)[0]), self.out).train.get("total_env_steps")
                     for n in (base, other)]
            if None in steps or steps[0] == steps[1]:
                continue
            at = min(steps)
            est = {(n, k): self.progress_at(n, p, at, k) for n in (base, other) for k in ("reward_mean", "D_dB")}
            if any(e.n_seeds == 0 for e in est.values()):
                continue
            L.append(f"At the same env steps ({at}, the shorter budget) on {p}, from the training progress rows "
                     f"(training-time stochastic actions on the training wind; mean of each run's last 10 rows, "
                     f"± 95% CI over seeds): reward {label(base)} {format_estimate(est[(base, 'reward_mean')])}, "
                     f"{label(other)} {format_estimate(est[(other, 'reward_mean')])}; D {label(base)} "
                     f"{format_estimate(est[(base, 'D_dB')])} dB, {label(other)} {format_estimate(est[(other, 'D_dB')])} dB.")
        return L

    def variants_section(self, res: dict) -> list[str]:
        """Each variant beside the nearest policy listed before it (:func:`variant_pairs`): what differs, and the
        difference in D, M, reward and recovery per preset and motion with its 95% CI."""
        exp = self.exp
        pairs = variant_pairs(exp)
        if not pairs:
            return []
        L = ['<a id="variants"></a>', "", "## What each variant changes", "",
             "Each learned variant beside the nearest learned policy of its algorithm listed before it in the "
             "experiment (the fewest differing settings; on a tie the plain policy: no env overrides, the "
             "algorithm's own base configs), on the same held-out episodes. Differs in: every resolved env field and training setting "
             "whose value differs (wall-time caps left out). Δ = variant - reference, mean over the wind types and speeds, "
             "± the 95% CI of the difference: Welch's t over the two policies' per-seed means (independent training "
             "runs); † with one seed each, paired over the evaluation episodes. D, reward, recovery: higher is "
             "better; M: lower is better.", ""]
        for base, other, presets in pairs:
            changes = {p: setting_changes(exp, base, other, p) for p in presets}
            text = {p: "; ".join(f"{k} {_value(a)} → {_value(b)}" for k, a, b in ch) or "nothing (same settings)"
                    for p, ch in changes.items()}
            about = [SETTING_MEANINGS[k] for k in dict.fromkeys(k for ch in changes.values() for k, _, _ in ch)
                     if k in SETTING_MEANINGS]
            L += [f"### {label(other)} vs {label(base)}" + (f": {', '.join(about)}" if about else ""), ""]
            if len(set(text.values())) == 1:
                L += [f"Differs in: {text[presets[0]]}.", ""]
            else:
                L += ["Differs in:", ""] + [f"- {p}: {t}" for p, t in text.items()] + [""]
            if any(k == "train.total_env_steps" for ch in changes.values() for k, _, _ in ch):
                L += ["The training budgets differ: the difference mixes the change with the budget."]
                L += self.equal_budget_lines(base, other, presets) + [""]
            L += [f"| preset | motion | seeds ({label(base)} / {label(other)}) | D {label(base)} (dB) | D {label(other)} (dB) "
                  "| ΔD (dB) | ΔM train sampler (dB) | Δ reward | Δ recovery fraction |", "|---" * 9 + "|"]
            for p in presets:
                sa, sb = sources(exp, base, p), sources(exp, other, p)
                for m in exp.eval_motions(p):
                    grid = exp.grid(p, m)
                    ov = res[(p, m)]["overall"]
                    da, db = ov.get(base, {}).get("D_dB"), ov.get(other, {}).get("D_dB")
                    L.append(f"| {p} | {self.motion_name(p, m)} | {len(sa)} / {len(sb)} | "
                             f"{format_estimate(da) if da else 'n/a'} | {format_estimate(db) if db else 'n/a'} | "
                             + " | ".join(format_estimate(difference(self.cells, sa, sb, grid, k), _digits(k))
                                          for k in ("D_dB", "M_dB", "reward", "recovery_fraction")) + " |")
            L.append("")
        return L

    def generalisation_section(self, gen: dict) -> list[str]:
        exp = self.exp
        if not gen:
            return []
        L = ['<a id="generalisation"></a>', "", "## Generalisation", "",
             f"Reference scenario: every evaluated wind type at {exp.ref_speed:g} m/s (cross-size, cross-wind); "
             f"{exp.ref_wind} at {exp.ref_speed:g} m/s (noise, consensus rounds)"
             + (f"; motion {exp.ref_motion}" if exp.ref_motion else "") + ". D in dB, higher is better.", ""]
        if "cross_size" in gen:
            L += ['<a id="cross-size"></a>', "", "### Cross-size: MAPPO trained on one swarm size, run on another", "",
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
            L += ['<a id="cross-wind"></a>', "", "### Cross-wind: MAPPO trained on a single wind type, run on every wind type", "",
                  f"Same budget and hyperparameters as the main MAPPO runs; seeds {', '.join(map(str, cw['seeds']))}. "
                  "'train_env wind' is the main run (trained on the experiment's training wind).", "",
                  "| N | trained on | " + " | ".join(f"D {w} (dB)" for w in exp.winds) + " | D all (dB) |",
                  "|---" * (len(exp.winds) + 3) + "|"]
            for (p, tw), row in gen["cross_wind"].items():
                L.append(f"| {n_uavs_of(p)} | {tw or 'train_env wind (' + str(exp.train_env.get('wind', 'preset')) + ')'} | "
                         + " | ".join(format_estimate(row[w]["D_dB"]) for w in exp.winds) + f" | {format_estimate(row['all']['D_dB'])} |")
            L.append("")
        if "noise" in gen:
            L += self.noise_section(gen["noise"])
        if "consensus" in gen:
            L += self.consensus_section(gen["consensus"], gen["consensus_refs"])
        return L

    def ref_text(self, preset: str) -> str:
        exp = self.exp
        return f"{exp.ref_wind} at {exp.ref_speed:g} m/s, motion {self.motion_name(preset, exp.ref_motion_of(preset))}"

    def noise_section(self, rows: dict) -> list[str]:
        """One table per preset and swept key (D / reward per value) and a D-against-noise figure per preset."""
        exp = self.exp
        L = ['<a id="noise"></a>', "", f"### Noise robustness ({exp.ref_wind} at {exp.ref_speed:g} m/s)", "",
             "Each key is swept alone from the scenario's own value (the others stay at it): position_noise, std (m) of "
             "each UAV's own position estimate (white; at 0.1 m wavelength 1 cm is 0.63 rad of phase); "
             "position_bias_sigma, std (m) of its slowly varying (Gauss-Markov) bias; velocity_noise (m/s); "
             "wind_speed_noise and wind_speed_bias_sigma (m/s) of the shared wind-speed estimate; obs_delay_steps, how "
             "many decision steps old the observation is. The policies were trained at the preset's own values. "
             "Each entry: D (dB, higher is better) / reward (higher is better).", ""]
        for p in exp.presets:
            names = [n for n in exp.noise_policies if exp.on_preset(n, p)]
            if not names:
                continue
            L += [f"{p} ({self.ref_text(p)}):", ""]
            fig_rows, sweeps_ = {}, {}
            for k, vals in exp.noise.items():
                by_value = {v: exp.noise_scenario(p, k, v) for v in vals}
                sweeps_[k] = list(by_value)
                own = exp.base_noise(k, p)
                L += ["| policy | " + " | ".join(f"{k} {v:g} {NOISE_UNITS[k]}" + (" (the preset's own)" if v == own else "")
                                                  for v in by_value) + " |",
                      "|---" * (len(by_value) + 1) + "|"]
                for name in names:
                    cells = [rows[(p, name, sc)] for sc in by_value.values()]
                    L.append(f"| {label(name)} | " + " | ".join(f"{format_estimate(c['D_dB'])} / {format_estimate(c['reward'])}"
                                                             for c in cells) + " |")
                    fig_rows.update({(name, k, v): rows[(p, name, sc)] for v, sc in by_value.items()})
                L.append("")
            self.fig_dir.mkdir(parents=True, exist_ok=True)
            f = self.fig_dir / f"noise_{p}.png"
            own = {k: exp.base_noise(k, p) for k in exp.noise}
            if sweeps.noise_figure(fig_rows, sweeps_, names, p, self.ref_text(p), f, NOISE_UNITS, own=own):
                L += [f"![D against noise {p}]({self.rel(f)})", ""]
                self.sweep_figs.append((p, "D against noise and delay", f))
        return L

    def consensus_section(self, rows: dict, refs: dict) -> list[str]:
        """The decentralisation trade-off: D against consensus rounds per policy and range, tables and figures."""
        exp = self.exp
        c = exp.consensus
        L = ['<a id="consensus-rounds"></a>', "", "### The decentralisation trade-off: D against consensus rounds", "",
             "Each UAV's estimate of the swarm's mean phasor after R rounds of average consensus (Metropolis weights) "
             "over the graph of UAVs within the communication range (docs/model.md); 0 rounds: each UAV's own phasor; "
             f"{EXACT}: the exact mean (no communication limit). The learned policies were trained with their own "
             "env's rounds (default: the exact mean). References: the policies in the last rows on the same scenario "
             "(centralised learners and the oracle do not use the consensus). D in dB, higher is better.", ""]
        for p in exp.consensus_presets():
            names = [n for n in c["policies"] if exp.on_preset(n, p)]
            if not names:
                continue
            L += [f"{p} ({self.ref_text(p)}):", "",
                  "| policy | range (m) | " + " | ".join(f"D, {k} rounds" if k != EXACT else f"D, {EXACT}"
                                                          for k in c["rounds"]) + " |",
                  "|---" * (len(c["rounds"]) + 2) + "|"]
            fig_rows = {}
            for name in names:
                for r in c["comm_range"]:
                    L.append(f"| {label(name)} | {r:g} | " + " | ".join(format_estimate(rows[(p, name, r, k)]["D_dB"])
                                                                      for k in c["rounds"]) + " |")
                    fig_rows.update({(name, r, k): rows[(p, name, r, k)] for k in c["rounds"]})
            prefs = {n: e for (pp, n), e in refs.items() if pp == p}
            for n, e in prefs.items():
                L.append(f"| {label(n)} (reference) | - | " + " | ".join(format_estimate(e["D_dB"]) for _ in c["rounds"]) + " |")
            L.append("")
            self.fig_dir.mkdir(parents=True, exist_ok=True)
            f = self.fig_dir / f"consensus_{p}.png"
            if sweeps.consensus_figure(fig_rows, prefs, c["rounds"], c["comm_range"], names, p, self.ref_text(p), f):
                L += [f"![D against consensus rounds {p}]({self.rel(f)})", ""]
                self.sweep_figs.append((p, "D against consensus rounds", f))
        return L

    def paper_section(self, paper: dict) -> list[str]:
        exp = self.exp
        L = ['<a id="paper-values"></a>', "", "## The paper's values beside ours", ""]
        if not any(paper.values()):
            return L + ["Not measured (paper_values.swarms is 0).", ""]
        L += [f"Measured on {exp.paper_swarms} random paper-geometry swarms (seed {exp.paper_seed}) in their initial "
              "calibrated state (t = 0: phases steered to the BS, the amplitude optimum as weights). 'Paper's way': "
              "directivity normalised by the upper hemisphere and M on a 1-degree theta-phi grid; 'exact': the "
              f"closed-form sphere directivity and M with `{exp.refined().describe()}`. Mean ± 95% CI over swarms; "
              "D higher is better, M lower is better (M > 0 dB: a sidelobe stronger than the beam toward the BS).", "",
              "| preset | N | quantity | paper | ours, paper's way | ours, exact | ours, the preset's training sampler |",
              "|---|---|---|---|---|---|---|"]
        for p in exp.presets:
            d = paper.get(p)
            if not d:
                continue
            n, v = d["n_uavs"], d["values"]
            mc = lambda k: format_estimate(estimate_of(v[k]))
            rep = PAPER_REPORTED.get(n, {})
            L.append(f"| {p} | {n} | D (dB) | {rep.get('D_dB', 'n/a')} | {mc('D_hemisphere_dB')} | {mc('D_sphere_dB')} | - |")
            L.append(f"| {p} | {n} | M (dB) | {rep.get('M_dB', 'n/a')} | {mc('M_grid1_dB')} | {mc('M_refined_dB')} | "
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
                "Setup: learned policies " + (", ".join(label(a) for a in exp.learned()) or "none") +
                ", trained once per swarm size and seed ("
                + (f"seeds {', '.join(map(str, exp.seeds))}" + (" for the algorithms; " if exp.variants else "")
                   if exp.algos else "")
                + ("the variants' own seeds, base configs and env / train overrides in experiment.yaml"
                   if exp.variants else "") + ") on the training env "
                f"`{json.dumps(plain_yaml(exp.train_env))}`; fixed policies " + (", ".join(exp.fixed_policies) or "none") +
                (f" ({', '.join(sorted(set(PHASOR_POLICIES) & set(exp.fixed_policies)))} evaluated with shared: phasor, "
                 "the swarm's mean phasor they read)" if set(PHASOR_POLICIES) & set(exp.fixed_policies) else "") +
                f". Evaluation: every policy on the same {exp.episodes} held-out episodes (seed {exp.eval_seed}) per scenario; "
                f"scenarios = " + (f"motions {', '.join(exp.motions)} x " if exp.motions else "") +
                f"wind types {', '.join(exp.winds)} x mean speeds {', '.join(f'{v:g}' for v in exp.speeds)} m/s; "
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
    res = {}  # {(preset, Scenario motion field): tables with their figures}
    with progress_bar(len(exp.presets) + 1, "report", progress) as bar:
        for p in exp.presets:
            for m in exp.eval_motions(p):
                res[(p, m)] = preset_tables(exp, cells, p, m)
                res[(p, m)]["figs"] = rep.preset_figures(p, res[(p, m)], m)
            bar.update()
        gen = generalisation_tables(exp, cells)
        paper = {p: cached_paper_values(exp, p, out) for p in exp.presets}
        L = rep.header(command, times)
        L += rep.contents(res, gen)
        L += rep.policies_section()
        L += rep.budget_section()
        for (p, m), r in res.items():
            L += rep.preset_section(p, r, m)
        L += rep.settings_section(res)
        L += rep.variants_section(res)
        L += rep.generalisation_section(gen)
        L += rep.paper_section(paper)
        L += rep.training_table()
        L += ['<a id="figures"></a>', "", "## Figures", ""]
        for (p, m), r in res.items():
            where = p + (f", motion {rep.motion_name(p, m)}" if exp.motions else "")
            for k, title in (("training", "training curves"), ("d_vs_m", "D against M"),
                             ("speed", "D and M against wind speed (headline policies)"),
                             ("speed_all", f"D and M against wind speed ({SPEED_FIGURES['speed_all']})"),
                             ("speed_fixed", f"D and M against wind speed ({SPEED_FIGURES['speed_fixed']})"),
                             ("beam", "beam before / degraded / recovered"), ("displacement", "swarm displacement")):
                for f in (lambda v: v if isinstance(v, list) else [v] if v else [])(r["figs"].get(k)):
                    L.append(f"- {where}, {title}: [{rep.rel(f)}]({rep.rel(f)})")
        for p, title, f in rep.sweep_figs:
            L.append(f"- {p}, {title}: [{rep.rel(f)}]({rep.rel(f)})")
        L.append("")
        path = Path(out) / "report.md"
        atomic_write_text(path, "\n".join(L) + "\n")
        bar.update()
    return path
