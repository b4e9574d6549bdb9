"""The comparison's tables, read from the cell cache (never evaluating): {key: {metric: MetricEstimate}}."""

from __future__ import annotations

import math
from typing import Optional

from .cells import CellCache
from .plan import cross_size_pairs, cross_wind_sources, policies, sources
from .spec import Experiment, Scenario
from ..physics.beam import recovery_fraction
from .stats import CEILING_KEY, summarise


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
