"""Run an experiment: train (or reuse) every run, then evaluate (or reuse) every cell.

The trainer and the evaluation function are passed in (``marl_vaa.train.train`` and
``marl_vaa.evaluate.evaluate_policy`` by default), so tests inject fakes. The runner writes no
report: :mod:`marl_vaa.report.comparison` reads its results back from the cell cache.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import torch

from ..evaluate import evaluate_policy, reference_trace
from ..runio import write_yaml
from ..train import train
from .cells import CellCache
from .paper_values import paper_values
from .plan import cross_size_cells, preset_cells
from .runs import RunBusy, Trainer, ensure_trained
from .spec import Experiment


def progress_bar(total: int, desc: str, enabled: bool):
    """A tqdm bar (``unit`` = items) that is silent when ``enabled`` is False."""
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, disable=not enabled, dynamic_ncols=True, leave=False)


@dataclass
class RunTimes:
    """Seconds spent by one invocation: training, and everything (training, evaluation, measurement)."""

    train_seconds: float = 0.0
    wall_seconds: float = 0.0


def check_presets(exp, only_presets: Optional[list[str]]) -> None:
    """Raise ValueError when ``only_presets`` (``--presets``) names a preset that is not in the experiment ``exp``."""
    if only_presets is not None:
        bad = [p for p in only_presets if p not in exp.presets]
        if bad:
            raise ValueError(f"--presets {', '.join(bad)} not in the experiment's presets {exp.presets}")


class Runner:
    """Trains and evaluates an experiment into ``out`` (see ``marl_vaa.experiments`` for the layout)."""

    def __init__(self, exp: Experiment, out: Path, trainer: Trainer = train,
                 evaluate: Callable[..., dict] = evaluate_policy, reference: Callable[..., dict] = reference_trace,
                 log: Callable[[str], None] = print, progress: bool = False, reverse: bool = False,
                 extend: bool = False):
        self.exp, self.out, self.log, self.progress = exp, Path(out), log, progress
        self.reverse = reverse  # walk runs and cells last-first: a second worker on the same presets meets the first
        self.extend = extend  # continue finished runs trained with a smaller env-step budget (runs.extend_budget)
        self.busy: set[str] = set()  # runs another worker is training now: their cells are left to a later pass
        self.trainer = trainer
        self.cells = CellCache(exp, self.out, log, evaluate=evaluate, reference=reference)
        self.times = RunTimes()

    def check_presets(self, only_presets: Optional[list[str]]) -> None:
        """Raise ValueError when ``only_presets`` names a preset that is not in the experiment."""
        check_presets(self.exp, only_presets)

    def train_all(self, only_presets: Optional[list[str]] = None) -> None:
        """Train (or reuse, or resume) every run of the experiment, or of ``only_presets``."""
        exp = self.exp
        runs = exp.runs()
        if only_presets is not None:
            runs = [r for r in runs if r.preset in only_presets]
        runs = runs[::-1] if self.reverse else runs
        self.log(f"[compare] {exp.name}: {len(runs)} training runs, presets {exp.presets}, seeds {exp.seeds}")
        t0 = time.perf_counter()
        with progress_bar(len(runs), "training runs", self.progress) as bar:
            for spec in runs:
                bar.set_postfix_str(spec.label)
                try:
                    ensure_trained(exp, spec, self.out, self.trainer, self.log, extend=self.extend)
                except RunBusy as e:
                    self.mark_busy(spec.label, str(e))
                torch.set_num_threads(exp.torch_threads)
                bar.update()
        self.times.train_seconds = time.perf_counter() - t0

    def evaluate_all(self, presets: list[str], cross_size: bool) -> None:
        """Evaluate (or find cached) every cell of ``presets``, the paper values, and with ``cross_size``
        the cross-size cells (which need every preset's runs)."""
        todo = [c for p in presets for c in preset_cells(self.exp, p)]
        if cross_size:
            todo += cross_size_cells(self.exp)
        todo = list(dict.fromkeys(todo))
        todo = todo[::-1] if self.reverse else todo
        todo = self.ready_cells(todo)
        with progress_bar(len(todo) + len(presets), "evaluation cells", self.progress) as bar:
            for src, sc in todo:
                self.cells.ensure(src, sc)
                bar.update()
            for p in presets:
                paper_values(self.exp, p, self.out, self.log)
                bar.update()

    def mark_busy(self, label: str, why: str) -> None:
        """Record a run another worker is training now (its cells wait for a later pass)."""
        self.busy.add(label)
        self.log(f"[train] {label}: skipped, {why}")

    def ready_cells(self, todo: list) -> list:
        """The cells of ``todo`` whose policy can be evaluated now: those of runs another worker is training
        (``busy``) are left for a later pass, and counted in the log."""
        ready = [c for c in todo if isinstance(c[0], str) or c[0].label not in self.busy]
        if len(ready) < len(todo):
            self.log(f"[compare] {len(todo) - len(ready)} cells of the runs another worker is training "
                     f"({', '.join(sorted(self.busy))}) left for a later pass")
        return ready

    def run(self, only_presets: Optional[list[str]] = None) -> RunTimes:
        """Train and evaluate everything (or, with ``only_presets``, a partial run for one worker: those
        presets' runs, cells and paper values; workers on disjoint presets can share ``out`` at once:
        every file is written atomically and each run or cell belongs to one preset)."""
        exp = self.exp
        self.check_presets(only_presets)
        t_start = time.perf_counter()
        self.out.mkdir(parents=True, exist_ok=True)
        write_yaml(self.out / "experiment.yaml", exp.raw)
        torch.set_num_threads(exp.torch_threads)
        self.train_all(only_presets)
        presets = exp.presets if only_presets is None else list(only_presets)
        self.evaluate_all(presets, cross_size=only_presets is None)
        self.times.wall_seconds = time.perf_counter() - t_start
        if self.busy and only_presets is None:
            raise ValueError(f"runs {', '.join(sorted(self.busy))} are being trained by another worker; their cells "
                             f"were left and no report was written: run this command again when it has finished")
        return self.times
