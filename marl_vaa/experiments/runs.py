"""Training runs of an experiment: which are finished, which differ from what the experiment asks
for, and training (or resuming) the rest with a trainer that is passed in.

A run (``<out>/runs/<algo>-<preset>-s<seed>``) is finished when its ``policy.pt`` has
``meta["finished"]`` true; an unfinished recurrent run with a checkpoint is resumed, any other
unfinished run is trained again. A finished run whose saved config differs from what the
experiment asks for is an error (delete it or use another ``--out``), never silently reused.
While a process trains a run it holds ``<out>/runs/<run>.lock`` (host and pid): another worker on the
same folder gets :class:`RunBusy` for that run instead of training it a second time into the same
directory; a lock whose process has gone (same host) is taken over.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import time
from pathlib import Path
from typing import Callable, Iterator, Optional

import yaml

from ..artifacts import run_meta  # noqa: F401  (re-exported: the run-directory helpers are imported from here)
from ..train import RECURRENT_ALGOS, STOP_MESSAGES, TrainConfig
from ..yaml_input import load_yaml
from .spec import Experiment, RunSpec

# trainer(train_config, resume_dir=None, progress=False) -> policy path; marl_vaa.train.train is one
Trainer = Callable[..., Path]


def plain_yaml(x):
    """``x`` as plain JSON-compatible data, the way it reads back from a YAML file (for comparisons)."""
    return json.loads(json.dumps(yaml.safe_load(yaml.safe_dump(x)), sort_keys=True, default=str))




def _saved_train(run_dir: Path) -> dict:
    """The ``train`` block of ``run_dir/config.yaml`` ({} when there is none)."""
    p = Path(run_dir) / "config.yaml"
    saved = (load_yaml(p.read_text()) or {}) if p.is_file() else {}
    return saved.get("train") or {}


def run_finished(run_dir: Path) -> bool:
    """True when ``run_dir/policy.pt`` exists and its meta says the training finished. A policy that
    stopped at its env-step budget while config.yaml now asks for more (a run being extended, see
    :func:`extend_budget`, that was killed before it got there) is unfinished."""
    meta = run_meta(run_dir)
    if not meta.get("finished"):
        return False
    want = _saved_train(run_dir).get("total_env_steps")
    return not (meta.get("stop_reason") == STOP_MESSAGES["env_steps"] and want is not None
                and int(meta.get("env_steps", 0)) < int(want))


#: training schedules whose value at an env step depends on the budget: such a run cannot be extended exactly
BUDGET_DEPENDENT = {"lr_schedule": "linear"}


def extend_budget(run_dir: Path, tc: TrainConfig) -> Optional[int]:
    """If ``run_dir`` holds a finished recurrent run that differs from ``tc`` only in a smaller
    ``train.total_env_steps``, reached by its budget, with its final checkpoint, return that budget (the
    run can continue to ``tc``'s exactly as if it had been trained with it from the start); None when the
    configs are equal. ValueError (naming what differs) when the run cannot be extended to ``tc``."""
    diff = config_diff(run_dir, tc)
    if not diff:
        return None
    new = int(tc.train.get("total_env_steps", 0))
    old = _saved_train(run_dir).get("total_env_steps")
    meta = run_meta(run_dir)
    why = None
    if diff != ["train.total_env_steps"]:
        why = f"it differs in {', '.join(diff)}"
    elif tc.algo not in RECURRENT_ALGOS:
        why = f"{tc.algo} runs keep no resumable state"
    elif old is None or int(old) >= new:
        why = f"its budget {old} is not smaller than {new}"
    elif meta.get("stop_reason") != STOP_MESSAGES["env_steps"] or int(meta.get("env_steps", -1)) != int(old):
        why = f"it did not stop at its env-step budget ({meta.get('stop_reason', 'unfinished')})"
    elif not (Path(run_dir) / "checkpoints" / "latest.pt").is_file():
        why = "it has no checkpoint"
    else:
        bad = [f"train.{k}: {v}" for k, v in BUDGET_DEPENDENT.items() if tc.train.get(k) == v]
        if bad:
            why = f"its {', '.join(bad)} depends on the budget"
    if why:
        raise ValueError(f"{run_dir} holds a finished run that cannot be extended to {new} env steps: {why}; "
                         "delete it or use another --out")
    return int(old)


def config_diff(run_dir: Path, tc: TrainConfig) -> list[str]:
    """Keys (dotted) where the run's saved config.yaml differs from ``tc``; [] if equal or no saved config."""
    p = Path(run_dir) / "config.yaml"
    if not p.is_file():
        return []
    saved = load_yaml(p.read_text()) or {}
    want = tc.to_dict()
    diffs = []
    for k in ("algo", "seed", "env", "train"):
        a, b = plain_yaml(saved.get(k)), plain_yaml(want.get(k))
        if a == b:
            continue
        if isinstance(a, dict) and isinstance(b, dict):
            diffs += [f"{k}.{kk}" for kk in sorted(set(a) | set(b)) if a.get(kk) != b.get(kk)]
        else:
            diffs.append(k)
    return diffs


def plan_run(run_dir: Path, tc: TrainConfig, extend: bool = False,
             refuse_stale_checkpoint: bool = False) -> tuple[str, Optional[int]]:
    """What ``run_dir`` calls for to hold a run of ``tc``: ``("reuse", None)`` for a finished run with the same
    config; ``("extend", old_budget)`` with ``extend`` for a finished run that differs only in a smaller env-step
    budget (:func:`extend_budget`); ``("resume", None)`` for an unfinished recurrent run with a checkpoint and the
    same config; ``("train", None)`` otherwise (nothing there, or an unfinished run of another config, which
    starts again). ValueError for a finished run of another config and, with ``refuse_stale_checkpoint``, for an
    unfinished one whose checkpoint holds another config."""
    run_dir = Path(run_dir)
    finished = run_finished(run_dir)
    if finished and extend:
        old = extend_budget(run_dir, tc)
        if old is not None:
            return "extend", old
    diff = config_diff(run_dir, tc)
    checkpoint = (run_dir / "checkpoints" / "latest.pt").is_file()
    if diff and (finished or (refuse_stale_checkpoint and checkpoint)):
        hint = ", or extend a smaller env-step budget with --extend" if finished else ""
        raise ValueError(f"{run_dir} holds {'a finished' if finished else 'an unfinished'} run trained with a "
                         f"different config (differs in {', '.join(diff)}); delete it, use another --out{hint}")
    if finished:
        return "reuse", None
    if checkpoint and not diff and tc.algo in RECURRENT_ALGOS:
        return "resume", None
    return "train", None


class RunBusy(RuntimeError):
    """Another live process holds the run's lock: it is training that run now."""


def _holder_alive(holder: str) -> bool:
    """Whether the lock holder ``"host pid"`` may still run (another host's process cannot be checked: yes)."""
    host, _, pid = holder.rpartition(" ")
    if host != socket.gethostname():
        return True
    try:
        os.kill(int(pid), 0)
    except (ValueError, ProcessLookupError):
        return False
    except PermissionError:
        return True
    return True


@contextlib.contextmanager
def run_lock(run_dir: Path) -> Iterator[None]:
    """Hold ``<run_dir>.lock`` (``"host pid"``) while the block runs; RunBusy if a live process holds it.
    A lock left by a process that has gone (same host) is replaced; the lock is removed on exit."""
    lock = Path(run_dir).with_name(Path(run_dir).name + ".lock")
    lock.parent.mkdir(parents=True, exist_ok=True)
    for _ in range(3):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                holder = lock.read_text().strip()
            except OSError:
                holder = ""
            if holder and _holder_alive(holder):
                raise RunBusy(f"being trained by another worker ({holder}; its lock is {lock})") from None
            lock.unlink(missing_ok=True)  # its process has gone (or the file was half-written): take it over
            continue
        with os.fdopen(fd, "w") as f:
            f.write(f"{socket.gethostname()} {os.getpid()}")
        break
    else:
        raise RunBusy(f"could not take the lock {lock}")
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)


def ensure_trained(exp: Experiment, spec: RunSpec, out: Path, trainer: Trainer, log: Callable[[str], None] = print,
                   progress: bool = False, extend: bool = False) -> Path:
    """Train ``spec`` with ``trainer`` unless its run directory already holds a finished run (resume an
    unfinished recurrent run from its checkpoint); returns the run directory. With ``extend``, a finished
    recurrent run whose config differs only in a smaller env-step budget continues from its final checkpoint
    to the experiment's (:func:`extend_budget`; its policy file is replaced). Raises ValueError when a
    finished run was trained with a different config, RunBusy when another worker is training it now."""
    tc = exp.train_config(spec, out)
    run_dir = tc.resolved_run_dir()
    if plan_run(run_dir, tc, extend)[0] != "reuse":
        with run_lock(run_dir):
            action, old = plan_run(run_dir, tc, extend)  # another worker may have finished it during the wait
            if action != "reuse":
                _train(exp, spec, tc, action, old, trainer, log, progress)
                return run_dir
    log(f"[train] {spec.label}: finished run reused")
    return run_dir


def _train(exp: Experiment, spec: RunSpec, tc: TrainConfig, action: str, old: Optional[int], trainer: Trainer,
           log: Callable[[str], None], progress: bool) -> None:
    """Carry out :func:`plan_run`'s ``action``: extend a finished run from its ``old`` budget, resume an unfinished
    one from its checkpoint, or train the run from the start."""
    t0 = time.perf_counter()
    if action == "extend":
        log(f"[train] {spec.label}: extending from {old} to {tc.train['total_env_steps']} env steps")
        trainer(tc, resume_dir=tc.resolved_run_dir(), progress=progress)
    elif action == "resume":
        log(f"[train] {spec.label}: resuming from {tc.resolved_run_dir() / 'checkpoints' / 'latest.pt'}")
        trainer(tc, resume_dir=tc.resolved_run_dir(), progress=progress)
    else:
        budget = exp.variants[spec.variant].train_for(spec.preset) if spec.variant else exp.train_budget.get(spec.algo, {})
        log(f"[train] {spec.label}: training ({', '.join(f'{k}={v}' for k, v in budget.items())})")
        trainer(tc, progress=progress, overwrite=True)  # an unfinished or stale run of this cell: start again
    log(f"[train] {spec.label}: done in {time.perf_counter() - t0:.0f} s")


def stop_reason(meta: dict, budget: dict) -> str:
    """Why a run stopped, from its policy meta and its train block: the saved ``stopped_by`` (its names
    read as the budget or the cap), else the env-step budget or the wall-time cap it reached, else ``-``."""
    steps, wall = meta.get("env_steps"), meta.get("wall_time_s")
    total, cap = budget.get("total_env_steps"), budget.get("max_wall_time_s")
    budget_text = f"env-step budget ({total})" if total is not None else "env-step budget"
    cap_text = f"wall-time cap ({cap:g} s): not reproducible" if cap is not None else "wall-time cap: not reproducible"
    saved = meta.get("stopped_by")
    if saved is not None:  # the SB3 runs' names: env_steps / total_timesteps (the budget) or wall_time (the cap)
        return {"env_steps": budget_text, "total_timesteps": budget_text, "wall_time": cap_text}.get(str(saved), str(saved))
    if steps is not None and total is not None and steps >= total:
        return budget_text
    if wall is not None and cap is not None and wall >= cap:
        return cap_text
    return "-"


def stored_train_seconds(exp: Experiment, out: Path) -> tuple[int, float]:
    """(runs with a wall time, their summed training seconds) over every run of ``exp`` stored in ``out``."""
    n, total = 0, 0.0
    for spec in exp.runs():
        wall = run_meta(Path(out) / "runs" / spec.label).get("wall_time_s")
        if wall:
            n, total = n + 1, total + float(wall)
    return n, total


__all__ = ["Trainer", "RunBusy", "run_lock", "plain_yaml", "run_meta", "run_finished", "config_diff", "ensure_trained", "stop_reason",
           "stored_train_seconds"]
