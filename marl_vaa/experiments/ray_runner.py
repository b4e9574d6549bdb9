"""Run an experiment's training runs and evaluation cells as Ray tasks (``marl-vaa compare --executor ray``).

:class:`RayRunner` is a :class:`~.runner.Runner` whose training runs, oracle references and evaluation
cells are Ray tasks, each declaring ``num_cpus = torch_threads`` (and one GPU when its env config's
``device`` is CUDA). Each task writes what the local executor writes (the run folder, the cell JSON,
atomically), with the same trainer and evaluation function, so the run folders, the cell cache and
the report are the same; what is already finished is not sent again, so an interrupted run resumes.
The report is written by the driver, as with the local executor.

With no address a new Ray starts on this machine (``address="local"``: never one that is already
running); with ``address`` (``"auto"`` or ``"HOST:6379"`` of a ``ray start --head``) it joins that
cluster. On a cluster ``out`` must be a folder every node sees
at the same path (a shared file system). Needs ``pip install marl-vaa[ray]``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Optional

import torch

from .cells import CellCache, MissingCell, reference_scenario
from .paper_values import paper_values
from .plan import cross_size_cells, preset_cells
from .runner import Runner, progress_bar
from .runs import RunBusy, ensure_trained, plan_run


def import_ray():
    """The ``ray`` module, or ValueError with the install line when Ray is not installed."""
    try:
        import ray
    except ImportError:
        raise ValueError("--executor ray needs Ray: pip install 'marl-vaa[ray]' (or use the default --executor local)")
    return ray


def _gpus(device: str) -> int:
    return 1 if str(device).startswith("cuda") else 0


def _train_task(exp, spec, out: str, trainer, extend: bool = False) -> tuple[str, str]:
    """(run label, "" or why it was skipped: another worker holds its lock and is training it now)."""
    torch.set_num_threads(exp.torch_threads)
    try:
        ensure_trained(exp, spec, Path(out), trainer, log=lambda s: print(s, flush=True), extend=extend)
    except RunBusy as e:
        return spec.label, str(e)
    return spec.label, ""


def _reference_task(exp, sc, out: str, evaluate, reference) -> str:
    torch.set_num_threads(exp.torch_threads)
    CellCache(exp, Path(out), log=lambda s: None, evaluate=evaluate, reference=reference).reference(sc)
    return sc.label


def _cell_task(exp, source, sc, out: str, evaluate, reference) -> float:
    torch.set_num_threads(exp.torch_threads)
    cache = CellCache(exp, Path(out), log=lambda s: print(s, flush=True), evaluate=evaluate, reference=reference)
    cache.ensure(source, sc)
    return cache.eval_seconds


class RayRunner(Runner):
    """A Runner whose training runs and evaluation cells run as Ray tasks (see the module docstring).

    ``address``: None starts a local Ray (``num_cpus`` CPUs, default all); otherwise the cluster to join.
    """

    def __init__(self, *args, address: Optional[str] = None, num_cpus: Optional[int] = None, **kwargs):
        super().__init__(*args, **kwargs)
        self.address, self.num_cpus = address, num_cpus
        self._evaluate, self._reference = self.cells.evaluate_fn, self.cells.reference_fn
        self.ray = import_ray()

    def _start(self) -> None:
        ray = self.ray
        if ray.is_initialized():
            return
        if self.address is None:
            ray.init(address="local", num_cpus=self.num_cpus, include_dashboard=False)  # a new Ray, never another's
        else:
            ray.init(address=self.address)

    def _wait(self, refs: list, desc: str) -> list:
        """Results of every task; when some failed, the others still finish (their work is kept for the
        resume) and the first error is raised after them."""
        ray, results, errors = self.ray, [], []
        with progress_bar(len(refs), desc, self.progress) as bar:
            pending = list(refs)
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                try:
                    results.append(ray.get(done[0]))
                except Exception as e:  # a task's own error, wrapped by Ray
                    errors.append(e)
                bar.update()
        if errors:
            cause = getattr(errors[0], "cause", None)
            if isinstance(cause, ValueError):
                raise cause
            raise RuntimeError(f"{len(errors)} of {len(refs)} {desc} failed; finished ones are kept, run the "
                               f"same command again to resume. First error: {errors[0]}") from errors[0]
        return results

    def train_all(self, only_presets: Optional[list[str]] = None) -> None:
        """Every unfinished training run of the experiment (or of ``only_presets``) as one Ray task each."""
        exp, out = self.exp, self.out
        runs = [r for r in exp.runs() if only_presets is None or r.preset in only_presets]
        todo = [r for r in runs if plan_run(out / "runs" / r.label, exp.train_config(r, out), self.extend)[0] != "reuse"]
        self.log(f"[compare] {exp.name}: {len(runs)} training runs ({len(runs) - len(todo)} finished), "
                 f"presets {exp.presets}, seeds {exp.seeds}; Ray tasks of {exp.torch_threads} CPU(s)")
        for r in runs:
            if r not in todo:
                ensure_trained(exp, r, out, self.trainer, self.log)  # checks the config, logs the reuse
        t0 = time.perf_counter()
        if todo:
            self._start()
            task = self.ray.remote(_train_task)
            refs = [task.options(num_cpus=exp.torch_threads, num_gpus=_gpus(exp.train_config(r, out).env.get("device", "cpu")),
                                 name=f"train {r.label}").remote(exp, r, str(out), self.trainer, self.extend) for r in todo]
            for label, busy in self._wait(refs, "training runs"):
                if busy:  # as with the local executor: its cells wait for a later pass
                    self.mark_busy(label, busy)
        self.times.train_seconds = time.perf_counter() - t0

    def evaluate_all(self, presets: list[str], cross_size: bool) -> None:
        """Oracle references, then every missing cell, as Ray tasks; the paper values on the driver."""
        exp, out = self.exp, self.out
        todo = [c for p in presets for c in preset_cells(exp, p)]
        if cross_size:
            todo += cross_size_cells(exp)
        todo = list(dict.fromkeys(todo))
        missing = []
        for src, sc in self.ready_cells(todo):
            try:
                self.cells.get(src, sc)
            except MissingCell:
                missing.append((src, sc))
        if missing:
            self._start()
            scenarios = list(dict.fromkeys(reference_scenario(sc) for _, sc in missing))  # one task per reference
            opts = lambda sc: dict(num_cpus=exp.torch_threads, num_gpus=_gpus(exp.eval_env_config(sc).device))  # noqa: E731
            ref_task, cell_task = self.ray.remote(_reference_task), self.ray.remote(_cell_task)
            self._wait([ref_task.options(**opts(sc), name=f"reference {sc.label}").remote(
                exp, sc, str(out), self._evaluate, self._reference) for sc in scenarios], "oracle references")
            seconds = self._wait([cell_task.options(**opts(sc), name=f"cell {sc.label}").remote(
                exp, src, sc, str(out), self._evaluate, self._reference) for src, sc in missing], "evaluation cells")
            for src, sc in missing:  # read back what the tasks wrote, counted as evaluated (not reused)
                self.cells.get(src, sc)
            self.cells.reused -= len(missing)
            self.cells.evaluated += len(missing)
            self.cells.eval_seconds += sum(seconds)
        for p in presets:
            paper_values(exp, p, out, self.log)


def make_runner(executor: str, exp, out: Path, address: Optional[str] = None, **kwargs) -> Runner:
    """The Runner of ``executor`` (``"local"``: in this process, the default; ``"ray"``: Ray tasks)."""
    if executor == "local":
        if address is not None:
            raise ValueError("--address needs --executor ray")
        return Runner(exp, out, **kwargs)
    if executor == "ray":
        if kwargs.pop("reverse", False):
            raise ValueError("--reverse is for local workers (Ray runs every task at once, in no order)")
        return RayRunner(exp, out, address=address, **kwargs)
    raise ValueError(f"unknown executor {executor!r}; allowed: local, ray")


EXECUTORS = ("local", "ray")
__all__ = ["EXECUTORS", "RayRunner", "import_ray", "make_runner"]
