"""The comparison's tables, read from the cell cache (never evaluating): {key: {metric: MetricEstimate}}."""

from __future__ import annotations

import math
from typing import Optional

from .cells import CellCache
from .plan import cross_size_pairs, cross_wind_sources, policies, sources
from .spec import Experiment, Scenario
from .stats import summarise


def estimates(cells: CellCache, srcs: dict, scenarios: list[Scenario]) -> dict:
    """{metric: MetricEstimate} of the sources {seed: source} over ``scenarios``, from cached cells only."""
    return summarise({seed: [cells.get(src, sc) for sc in scenarios] for seed, src in srcs.items()})


def preset_tables(exp: Experiment, cells: CellCache, preset: str, motion: Optional[str] = None) -> dict:
    """{"by_ws": {(policy, wind, speed): ...}, "by_wind": {(policy, wind): ... over speeds},
    "overall": {policy: ... over the grid}} for ``preset`` under ``motion`` (a Scenario motion field:
    None is the base motion), every policy compared on ``preset``."""
    by_wind, by_ws, overall = {}, {}, {}
    for p in policies(exp, preset):
        src = sources(exp, p, preset)
        for w in exp.winds:
            for v in exp.speeds:
                by_ws[(p, w, v)] = estimates(cells, src, [Scenario(preset, w, v, motion=motion)])
            by_wind[(p, w)] = estimates(cells, src, [Scenario(preset, w, v, motion=motion) for v in exp.speeds])
        overall[p] = estimates(cells, src, exp.grid(preset, motion))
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
