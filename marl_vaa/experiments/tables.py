"""The comparison's tables, read from the cell cache (never evaluating): {key: {metric: MetricEstimate}}."""

from __future__ import annotations

import dataclasses
import math
from typing import Optional

import numpy as np

from .cells import CellCache
from .plan import cross_size_pairs, cross_wind_sources, policies, sources
from .spec import CENTRALISED_ALGOS, Experiment, Scenario
from ..evaluate import mean_ci, t975
from ..physics.beam import recovery_fraction
from ..train import RECURRENT_ALGOS
from .stats import CEILING_KEY, MetricEstimate, cell_value, summarise


#: the fixed policy whose D is the ceiling of the realistic setting (every true future position over the hold)
CEILING = "clairvoyant"


def with_ceiling(cell: dict, ceiling: dict) -> dict:
    """``cell`` with ``recovery_vs_ceiling`` = (D - D_static) / (D_ceiling - D_static) (dB values) added to its
    summary and episodes, from the ``ceiling`` policy's cell on the same scenario (the same held-out episodes);
    nan where the ceiling gains less than MIN_GAP_DB over static."""
    s = dict(cell["summary"])
    s[CEILING_KEY] = recovery_fraction(s["D_dB"], s["static_D_dB"], ceiling["summary"]["D_dB"])
    eps = [dict(e, **{CEILING_KEY: recovery_fraction(e["D_dB"], e["static_D_dB"], c["D_dB"])})
           for e, c in zip(cell["episodes"], ceiling["episodes"])]
    return {**cell, "summary": s, "episodes": eps}


def estimates(cells: CellCache, srcs: dict, scenarios: list[Scenario], ceiling: Optional[str] = None) -> dict:
    """{metric: MetricEstimate} of the sources {seed: source} over ``scenarios``, from cached cells only; with
    ``ceiling`` (a fixed policy evaluated on the same scenarios) also the recovery relative to its D."""
    by_seed = {seed: [cells.get(src, sc) for sc in scenarios] for seed, src in srcs.items()}
    if ceiling is not None:
        tops = [cells.get(ceiling, sc) for sc in scenarios]
        by_seed = {seed: [with_ceiling(c, t) for c, t in zip(cs, tops)] for seed, cs in by_seed.items()}
    return summarise(by_seed)


def ceiling_of(exp: Experiment, preset: str) -> Optional[str]:
    """:data:`CEILING` where the experiment evaluates it on ``preset``, else None."""
    return CEILING if CEILING in exp.fixed_policies and exp.on_preset(CEILING, preset) else None


def preset_tables(exp: Experiment, cells: CellCache, preset: str, motion: Optional[str] = None) -> dict:
    """{"by_ws": {(policy, wind, speed): ...}, "by_wind": {(policy, wind): ... over speeds},
    "overall": {policy: ... over the grid}} for ``preset`` under ``motion`` (a Scenario motion field:
    None is the base motion), every policy compared on ``preset``."""
    by_wind, by_ws, overall = {}, {}, {}
    top = ceiling_of(exp, preset)
    for p in policies(exp, preset):
        src = sources(exp, p, preset)
        for w in exp.winds:
            for v in exp.speeds:
                by_ws[(p, w, v)] = estimates(cells, src, [Scenario(preset, w, v, motion=motion)], top)
            by_wind[(p, w)] = estimates(cells, src, [Scenario(preset, w, v, motion=motion) for v in exp.speeds], top)
        overall[p] = estimates(cells, src, exp.grid(preset, motion), top)
    return {"by_wind": by_wind, "by_ws": by_ws, "overall": overall}


def best_learned(exp: Experiment, overall: dict) -> Optional[str]:
    """The learned policy with the highest overall D (None when none has a finite D)."""
    learned = [a for a in exp.learned() if a in overall and math.isfinite(overall[a]["D_dB"].mean)]
    return max(learned, key=lambda a: overall[a]["D_dB"].mean) if learned else None


def _by_ref_wind(exp: Experiment, cells: CellCache, src: dict, preset: str) -> dict:
    scs = exp.ref_scenarios(preset)
    row = {sc.wind: estimates(cells, src, [sc]) for sc in scs}
    row["all"] = estimates(cells, src, scs)
    return row


def generalisation_tables(exp: Experiment, cells: CellCache) -> dict:
    """The generalisation tables that the experiment asks for: ``cross_size`` {(policy, trained on,
    evaluated on): {wind or "all": ...}}, ``cross_wind`` {(preset, trained wind): ...}, ``noise``
    {(preset, policy, scenario): ...} and ``consensus`` {(preset, policy, comm_range, rounds): ...} with
    its ``consensus_refs`` {(preset, policy): ... on the reference scenario}."""
    gen = {}
    if exp.cross_size:
        rows = {}
        for a, tp, ep in cross_size_pairs(exp):
            rows[(a, tp, ep)] = _by_ref_wind(exp, cells, sources(exp, a, tp), ep)
        for ep in dict.fromkeys(p for g in exp.cross_size_groups for p in g):
            for p in ("phase_rule", "oracle"):
                if p in exp.fixed_policies and exp.on_preset(p, ep):
                    rows[(p, None, ep)] = _by_ref_wind(exp, cells, {None: p}, ep)
        gen["cross_size"] = rows
    if exp.cross_wind:
        rows = {}
        for p in exp.cross_wind["presets"]:
            for tw in [None] + list(exp.cross_wind["winds"]):
                rows[(p, tw)] = _by_ref_wind(exp, cells, cross_wind_sources(exp, p, tw), p)
        gen["cross_wind"] = rows
    if exp.noise and exp.noise_policies:
        rows = {}
        for p in exp.presets:
            for name in exp.noise_policies:
                if exp.on_preset(name, p):
                    for sc in exp.noise_scenarios(p):
                        rows[(p, name, sc)] = estimates(cells, sources(exp, name, p), [sc])
        gen["noise"] = rows
    if exp.consensus:
        rows, refs = {}, {}
        for p in exp.consensus_presets():
            for name in exp.consensus["policies"]:
                if not exp.on_preset(name, p):
                    continue
                for r in exp.consensus["comm_range"]:
                    for k, sc in exp.consensus_scenarios(p, r):
                        rows[(p, name, r, k)] = estimates(cells, sources(exp, name, p), [sc])
            for name in exp.consensus["references"]:
                if exp.on_preset(name, p):
                    refs[(p, name)] = estimates(cells, sources(exp, name, p), [exp.ref_scenario(p)])
        gen["consensus"], gen["consensus_refs"] = rows, refs
    return gen


# ---------------------------------------------------------------------- paired comparisons of two policies
#: training settings that cap a run rather than define it (left out of what two variants differ in)
CAP_KEYS = ("max_wall_time_s",)


def seed_means(cells: CellCache, srcs: dict, scenarios: list[Scenario], key: str) -> dict:
    """{seed: mean over ``scenarios`` of the cells' ``key``} (seeds without a finite value left out), from
    cached cells only: the per-seed values whose mean and CI the tables show."""
    out = {}
    for seed, src in srcs.items():
        vals = [v for v in (cell_value(cells.get(src, sc), key) for sc in scenarios) if math.isfinite(v)]
        if vals:
            out[seed] = float(np.mean(vals))
    return out


def difference(cells: CellCache, base: dict, other: dict, scenarios: list[Scenario], key: str = "D_dB") -> MetricEstimate:
    """``other`` minus ``base`` (two {seed: source} mappings) of metric ``key`` over ``scenarios``: the mean
    difference and its 95% CI. With >= 2 seeds each: Welch's t over the per-seed means (``basis`` seeds,
    ``n_seeds`` the smaller count); with one seed each: paired over the shared held-out episodes (``basis``
    episodes); otherwise the mean difference without a CI."""
    a, b = seed_means(cells, base, scenarios, key), seed_means(cells, other, scenarios, key)
    if not a or not b:
        return MetricEstimate(float("nan"), float("nan"), 0, "none")
    xa, xb = np.array(list(a.values())), np.array(list(b.values()))
    diff = float(xb.mean() - xa.mean())
    if len(xa) >= 2 and len(xb) >= 2:
        va, vb = xa.var(ddof=1) / len(xa), xb.var(ddof=1) / len(xb)
        se = math.sqrt(va + vb)
        if se == 0.0:
            return MetricEstimate(diff, 0.0, min(len(xa), len(xb)), "seeds")
        dof = (va + vb) ** 2 / (va ** 2 / (len(xa) - 1) + vb ** 2 / (len(xb) - 1))
        return MetricEstimate(diff, t975(dof) * se, min(len(xa), len(xb)), "seeds")
    if len(xa) == 1 and len(xb) == 1:
        (src_a,), (src_b,) = base.values(), other.values()
        pairs = []
        for sc in scenarios:
            ea, eb = cells.get(src_a, sc)["episodes"], cells.get(src_b, sc)["episodes"]
            pairs += [float(y[key]) - float(x[key]) for x, y in zip(ea, eb)
                      if all(isinstance(e.get(key), (int, float)) and math.isfinite(e[key]) for e in (x, y))]
        m, ci = mean_ci(pairs)
        return MetricEstimate(m, ci, 1, "episodes")
    return MetricEstimate(diff, float("nan"), min(len(xa), len(xb)), "seeds")


def _settings(exp: Experiment, name: str, preset: str) -> dict:
    """{field: value} of a learned policy's first run on ``preset``: its env (``env.<field>``, the resolved
    EnvConfig) and its training settings (``train.<field>``: the parsed hyperparameters), caps left out."""
    from pathlib import Path

    tc = exp.train_config(exp.run_spec(name, preset, exp.seeds_of(name, preset)[0]), Path("out") / exp.name)
    env = {f"env.{k}": v for k, v in tc.env_config().to_dict().items() if k != "seed"}
    if tc.algo in RECURRENT_ALGOS:
        hp = {k: v for k, v in dataclasses.asdict(tc.ppo_config()).items() if k != "wiring"}
    else:
        st = tc.sb3_settings()
        hp = {**{k: getattr(st, k) for k in ("num_envs", "total_env_steps")}, **st.hyperparams}
    return {**env, **{f"train.{k}": v for k, v in hp.items() if k not in CAP_KEYS}}


def setting_changes(exp: Experiment, base: str, other: str, preset: str) -> list[tuple]:
    """[(field, base value, other value)] where two learned policies' runs on ``preset`` differ (env fields
    as ``env.<field>``, training settings as ``train.<field>``; wall-time caps left out)."""
    a, b = _settings(exp, base, preset), _settings(exp, other, preset)
    return [(k, a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]


def base_of(exp: Experiment, algo: str) -> Optional[str]:
    """The plain learned policy of ``algo``: the algorithm itself when in ``algos``, else the first variant
    of it with no env overrides and the algorithm's own base configs (None when there is none)."""
    if algo in exp.algos:
        return algo
    for name, v in exp.variants.items():
        if v.algo == algo and not v.env and all(stem == f"{algo}-{p}" for p, stem in v.config.items()):
            return name
    return None


def variant_pairs(exp: Experiment) -> list[tuple[str, str, list]]:
    """[(reference, variant, presets)]: each learned policy set beside the nearest learned policy of its
    algorithm listed before it (the fewest differing settings, :func:`setting_changes`, averaged over the
    presets both have runs on; the plain policy of the algorithm, :func:`base_of`, wins a tie), in the
    experiment's order. A variant that changes one thing from another variant is then measured against it,
    not against a policy that differs in several."""
    out = []
    learned = exp.learned()
    for i, name in enumerate(learned):
        algo = exp.algo_of(name)
        base = base_of(exp, algo)
        if base is None or base == name:
            continue
        options = []  # (distance, reference, common presets); the base first, so that min() gives it a tie
        for ref in [base] + [n for n in learned[:i] if n != base and exp.algo_of(n) == algo]:
            common = [p for p in exp.presets if exp.on_preset(ref, p) and exp.on_preset(name, p)]
            if common:
                options.append((sum(len(setting_changes(exp, ref, name, p)) for p in common) / len(common), ref, common))
        if options:
            _, ref, common = min(options, key=lambda o: o[0])
            out.append((ref, name, common))
    return out


def is_centralised(exp: Experiment, name: str) -> bool:
    """Whether a learned policy's actor reads the global state (its algorithm is in CENTRALISED_ALGOS)."""
    return exp.algo_of(name) in CENTRALISED_ALGOS
