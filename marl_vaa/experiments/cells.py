"""The cell cache: one JSON file per evaluated (policy, scenario) cell under ``<out>/cells``.

A cell is ``<out>/cells/<policy>/<scenario>-<hash>.json``, written atomically; the hash covers the
scenario's full EnvConfig, the episodes, the evaluation seed, the refined sampler and the policy
file's bytes, so a changed setting re-evaluates. The per-step oracle and static directivity of a
scenario (``evaluate.reference_trace``) is solved once and shared by every policy's cell, cached
under ``<out>/cells/_reference``.

:meth:`CellCache.ensure` evaluates a missing cell with the evaluation function it was given;
:meth:`CellCache.get` only reads (it never evaluates), so aggregation cannot start an evaluation.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from pathlib import Path
from typing import Callable, Optional, Union

from ..algos.policies import retarget
from ..config import EnvConfig
from ..evaluate import evaluate_policy, reference_trace, resolve_policy
from ..runio import write_json
from .spec import SHARING_FIELDS, Experiment, RunSpec, Scenario

Source = Union[str, RunSpec]  # a fixed policy's name or a training run


class MissingCell(LookupError):
    """A cell that was never evaluated was asked for (evaluate it with :meth:`CellCache.ensure` first)."""


def sha1_file(path: Path) -> str:
    """Hex SHA-1 of a file's bytes."""
    h = hashlib.sha1()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


#: the EnvConfig fields of the first release; a field added later enters a cache key only when it is set
#: away from its default, so cells cached before it existed stay valid
FIRST_RELEASE_FIELDS = frozenset((
    "n_uavs", "wavelength", "x_range", "y_range", "z_range", "d_min", "bs_position", "dt", "max_cycles", "wind",
    "wind_speed", "wind_direction", "wind_params", "motion", "motion_params", "observation", "agent_id",
    "position_noise", "wind_speed_noise", "wind_direction_noise", "reward", "action_penalty", "action_mode",
    "n_levels", "sampler", "sampler_params", "mainlobe", "directivity_domain", "info_oracle", "device", "dtype"))


def env_key(cfg: EnvConfig) -> dict:
    """The scenario part of a cell's cache key: ``cfg.to_dict()`` without later fields left at their default."""
    d, default = cfg.to_dict(), EnvConfig().to_dict()
    return {k: v for k, v in d.items() if k in FIRST_RELEASE_FIELDS or v != default[k]}


def reference_config(cfg: EnvConfig) -> EnvConfig:
    """The env config an oracle reference is solved on: ``cfg`` with the sharing fields (``spec.SHARING_FIELDS``:
    what the UAVs observe, never the physics or a random draw) at their defaults, so every sharing mode and
    consensus round count of a scenario shares one reference (evaluate checks its static directivity)."""
    default = EnvConfig()
    observe_only = SHARING_FIELDS + ("displacement_frame", "phase_frame")  # the frames of the inputs, never the physics
    return cfg.replace(**{k: getattr(default, k) for k in observe_only})


def reference_scenario(sc: Scenario) -> Scenario:
    """The scenario whose oracle reference ``sc`` shares: ``sc`` without its sharing overrides (consensus
    rounds, communication range)."""
    return dataclasses.replace(sc, overrides=tuple((k, v) for k, v in sc.overrides if k not in SHARING_FIELDS))


def source_name(source) -> Optional[str]:
    """The experiment's policy name of a source (a fixed name, or a RunSpec's variant or algorithm)."""
    return source if isinstance(source, str) else source.name


def digest(key: dict) -> str:
    """Short content hash of a cache key (JSON, sorted keys): part of a cached file's name."""
    return hashlib.sha1(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:10]


def read_cached(path: Path) -> Optional[dict]:
    """The JSON at ``path``, or None when it is missing or unreadable (writes are atomic, so a corrupt
    file is one from elsewhere; it is recomputed and replaced)."""
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


class CellCache:
    """Evaluated cells of an experiment in ``out``: find, evaluate (``ensure``) or only read (``get``).

    ``evaluate`` and ``reference`` default to ``evaluate.evaluate_policy`` and
    ``evaluate.reference_trace``; tests pass fakes with the same signatures.
    """

    def __init__(self, exp: Experiment, out: Path, log: Callable[[str], None] = print,
                 evaluate: Callable[..., dict] = evaluate_policy, reference: Callable[..., dict] = reference_trace):
        self.exp, self.out, self.log = exp, Path(out), log
        self.evaluate_fn, self.reference_fn = evaluate, reference
        self._policies: dict = {}
        self._fingerprints: dict = {}
        self._memo: dict = {}  # path -> cell, so a cell used by several tables is read once
        self.evaluated = 0
        self.reused = 0
        self.eval_seconds = 0.0

    @staticmethod
    def policy_label(source: Source, target_preset: Optional[str] = None) -> str:
        """Folder name of a policy's cells: the fixed name or the run label, ``@<preset>`` when run on another size."""
        base = source if isinstance(source, str) else source.label
        return base + (f"@{target_preset}" if target_preset else "")

    def _fingerprint(self, source: Source) -> str:
        if isinstance(source, str):
            return source
        if source not in self._fingerprints:
            self._fingerprints[source] = sha1_file(self.out / "runs" / source.label / "policy.pt")
        return self._fingerprints[source]

    def policy(self, source: Source, n_uavs: Optional[int] = None):
        """The Policy of ``source`` (loaded once), retargeted to ``n_uavs`` UAVs when given."""
        key = (source, n_uavs)
        if key not in self._policies:
            if isinstance(source, str):
                pol = resolve_policy(source)
            else:
                pol = resolve_policy(str(self.out / "runs" / source.label))
                if n_uavs is not None:
                    pol = retarget(pol, n_uavs)
            self._policies[key] = pol
        return self._policies[key]

    def reference(self, sc: Scenario, cfg: Optional[EnvConfig] = None) -> dict:
        """The scenario's per-step oracle and static directivity, solved once and cached (``cfg``: the
        cell's env config, default the plain scenario's; solved on :func:`reference_config` of it)."""
        exp = self.exp
        cfg = reference_config(exp.eval_env_config(sc) if cfg is None else cfg)
        key = {"env": env_key(cfg), "episodes": exp.episodes, "seed": exp.eval_seed}
        path = self.out / "cells" / "_reference" / f"{reference_scenario(sc).label}-{digest(key)}.json"
        if path in self._memo:
            return self._memo[path]
        data = read_cached(path)
        if data is None:
            t0 = time.perf_counter()
            data = self.reference_fn(cfg, episodes=exp.episodes, seed=exp.eval_seed)
            self.eval_seconds += time.perf_counter() - t0
            write_json(path, data)
        self._memo[path] = data
        return data

    def _locate(self, source: Source, sc: Scenario):
        exp = self.exp
        cfg = exp.eval_env_config(sc, source_name(source))
        cross = (not isinstance(source, str)) and source.preset != sc.preset
        key = {"env": env_key(cfg), "episodes": exp.episodes, "seed": exp.eval_seed,
               "refined_episodes": exp.refined_episodes, "refined_sampler": exp.refined().describe(),
               "policy": self._fingerprint(source), "n_uavs": cfg.n_uavs if cross else None}
        label = self.policy_label(source, sc.preset if cross else None)
        return cfg, cross, key, label, self.out / "cells" / label / f"{sc.label}-{digest(key)}.json"

    def _read(self, path: Path) -> Optional[dict]:
        if path in self._memo:
            return self._memo[path]
        data = read_cached(path)
        if data is not None:
            self.reused += 1
            self._memo[path] = data
        return data

    def get(self, source: Source, sc: Scenario) -> dict:
        """{"summary": ..., "episodes": [...]} of a cell already evaluated; raises MissingCell otherwise."""
        *_, label, path = self._locate(source, sc)
        data = self._read(path)
        if data is None:
            raise MissingCell(f"cell {label} on {sc.label} was not evaluated ({path})")
        return data

    def ensure(self, source: Source, sc: Scenario) -> dict:
        """The cell of ``source`` (fixed name or RunSpec) on ``sc``, evaluated now when it is not cached."""
        exp = self.exp
        cfg, cross, key, label, path = self._locate(source, sc)
        data = self._read(path)
        if data is not None:
            return data
        pol = self.policy(source, cfg.n_uavs if cross else None)
        ref = self.reference(sc, cfg)
        t0 = time.perf_counter()
        kw = {"refined_steps": []} if exp.refined_episodes == 0 else {"refined_episodes": exp.refined_episodes,
                                                                       "refined_sampler": exp.refined()}
        res = self.evaluate_fn(pol, cfg, episodes=exp.episodes, seed=exp.eval_seed, keep_steps=False,
                               reference=ref, **kw)
        dt = time.perf_counter() - t0
        self.eval_seconds += dt
        self.evaluated += 1
        data = {"policy": label, "scenario": dataclasses.asdict(sc), "key": key, "eval_seconds": dt,
                "summary": res["summary"], "episodes": res["episodes"]}
        write_json(path, data)
        s = res["summary"]
        self.log(f"[eval] {label} on {sc.label}: D {s['D_dB']:.2f} dB, M {s['M_dB']:.2f} dB, "
                 f"reward {s['reward']:.2f} ({dt:.1f} s)")
        self._memo[path] = json.loads(json.dumps(data, default=float))
        return self._memo[path]

    def stored_eval_seconds(self) -> tuple[int, float]:
        """(cells, summed evaluation seconds) over every cell file in ``out`` (all invocations; oracle
        references and paper values not counted)."""
        n, total = 0, 0.0
        for c in (self.out / "cells").rglob("*.json"):
            if c.parent.name in ("_reference", "paper_values"):
                continue
            try:
                total += float(json.loads(c.read_text()).get("eval_seconds", 0.0))
                n += 1
            except (OSError, json.JSONDecodeError, TypeError, ValueError):
                pass
        return n, total
