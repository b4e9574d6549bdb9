"""The training study of docs/training.md: an experiment (configs/experiments/training.yaml) with one
evaluation scenario per preset, trained and evaluated by the experiment runner (several seeds, budgets in
env steps, resumable), and read back per preset: each policy's held-out metrics (mean and 95% CI over
training seeds), its runs' budgets and stop reasons, and the learning curves of every run (progress.csv).

Unlike ``marl-vaa compare`` on comparison.yaml (randomised training wind, a grid of evaluation winds),
every run here trains and is evaluated on its config's one scenario, so the page answers how each learner
learns; results.md answers which policy is best. ``train/training_report.py`` drives it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Optional

from ..runio import read_progress
from .cells import CellCache
from .plan import policies, sources
from .runner import Runner
from .runs import run_meta, stop_reason
from .spec import Experiment
from .stats import summarise

__all__ = ["EXPERIMENT", "RUN_KEYS", "check_study", "run_study", "study_results"]

EXPERIMENT = "configs/experiments/training.yaml"  #: the study's experiment file (bundled with the package)
RUN_KEYS = ("env_steps", "wall_time_s")  #: what the page shows of each run's policy meta (env steps, seconds)


def check_study(exp: Experiment) -> None:
    """Raise ValueError unless ``exp`` evaluates exactly one scenario per preset (the study's shape)."""
    for preset in exp.presets:
        n = len(exp.grid(preset))
        if n != 1:
            raise ValueError(f"the training study evaluates one scenario per preset; {exp.name} has {n} on {preset} "
                             "(allowed: eval.winds and eval.speeds of one value each, one motion)")


def run_study(exp: Experiment, out: Path, presets: Optional[list[str]] = None,
              log: Callable[[str], None] = print, **runner_kw) -> None:
    """Train and evaluate what the study still lacks in ``out`` (finished runs and cells are reused; an
    interrupted run resumes). ``presets``: a partial run for one worker (see ``Runner.run``)."""
    check_study(exp)
    Runner(exp, Path(out), log=log, **runner_kw).run(presets)


def study_results(exp: Experiment, out: Path) -> dict:
    """{preset: {"scenario": label, "policies": {name: entry}, "curves": {name: [progress rows per seed]}}} from
    the runs and cells in ``out`` (every cell must be evaluated: MissingCell otherwise). An entry holds
    ``learned`` (bool), ``estimates`` {metric: {mean, ci, n_seeds, basis}} (mean and 95% CI over seeds for a
    learned policy, over the episodes for a fixed one), ``per_seed`` {seed: D_dB} and, for a learned policy,
    ``runs`` {seed: {env_steps, wall_time_s, stop}}."""
    check_study(exp)
    out = Path(out)
    cells = CellCache(exp, out, log=lambda _: None)
    results = {}
    for preset in exp.presets:
        sc = exp.grid(preset)[0]
        entries, curves = {}, {}
        for name in policies(exp, preset):
            srcs = sources(exp, name, preset)
            by_seed = {seed: [cells.get(src, sc)] for seed, src in srcs.items()}
            est = summarise(by_seed)
            learned = name in exp.learned()
            entry = {"learned": learned,
                     "estimates": {k: {"mean": e.mean, "ci": e.ci, "n_seeds": e.n_seeds, "basis": e.basis}
                                   for k, e in est.items()},
                     "per_seed": {str(seed): cs[0]["summary"]["D_dB"] for seed, cs in by_seed.items()}}
            if learned:
                entry["runs"], curves[name] = {}, []
                for seed, spec in srcs.items():
                    run_dir = out / "runs" / spec.label
                    meta = run_meta(run_dir)
                    entry["runs"][str(seed)] = {**{k: meta.get(k) for k in RUN_KEYS},
                                                "stop": stop_reason(meta, exp.train_config(spec, out).train)}
                    curves[name].append(read_progress(run_dir))
            entries[name] = entry
        results[preset] = {"scenario": sc.label, "policies": entries, "curves": curves}
    return results
