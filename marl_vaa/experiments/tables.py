"""The comparison's tables, read from the cell cache (never evaluating): {key: {metric: MetricEstimate}}."""

from __future__ import annotations

import math
from typing import Optional

from .cells import CellCache
from .plan import cross_wind_sources, policies, sources
from .spec import CROSS_SIZE_ALGOS, Experiment, RunSpec, Scenario
from .stats import summarise


def estimates(cells: CellCache, srcs: dict, scenarios: list[Scenario]) -> dict:
    """{metric: MetricEstimate} of the sources {seed: source} over ``scenarios``, from cached cells only."""
    return summarise({seed: [cells.get(src, sc) for sc in scenarios] for seed, src in srcs.items()})


def preset_tables(exp: Experiment, cells: CellCache, preset: str) -> dict:
    """{"by_ws": {(policy, wind, speed): ...}, "by_wind": {(policy, wind): ... over speeds},
    "overall": {policy: ... over the grid}} for ``preset``."""
    by_wind, by_ws, overall = {}, {}, {}
    for p in policies(exp):
        src = sources(exp, p, preset)
        for w in exp.winds:
            for v in exp.speeds:
                by_ws[(p, w, v)] = estimates(cells, src, [Scenario(preset, w, v)])
            by_wind[(p, w)] = estimates(cells, src, [Scenario(preset, w, v) for v in exp.speeds])
        overall[p] = estimates(cells, src, exp.grid(preset))
    return {"by_wind": by_wind, "by_ws": by_ws, "overall": overall}


def best_learned(exp: Experiment, overall: dict) -> Optional[str]:
    """The learned algorithm with the highest overall D (None when none has a finite D)."""
    learned = [a for a in exp.algos if math.isfinite(overall[a]["D_dB"].mean)]
    return max(learned, key=lambda a: overall[a]["D_dB"].mean) if learned else None


def _by_ref_wind(exp: Experiment, cells: CellCache, src: dict, preset: str) -> dict:
    row = {w: estimates(cells, src, [Scenario(preset, w, exp.ref_speed)]) for w in exp.winds}
    row["all"] = estimates(cells, src, exp.ref_scenarios(preset))
    return row


def generalisation_tables(exp: Experiment, cells: CellCache) -> dict:
    """The generalisation tables that the experiment asks for: ``cross_size`` {(policy, trained on,
    evaluated on): {wind or "all": ...}}, ``cross_wind`` {(preset, trained wind): ...} and ``noise``
    {(preset, policy, scenario): ...}."""
    gen = {}
    if exp.cross_size:
        rows = {}
        for a in CROSS_SIZE_ALGOS:
            for tp in exp.presets:
                for ep in exp.presets:
                    rows[(a, tp, ep)] = _by_ref_wind(exp, cells, {s: RunSpec(a, tp, s) for s in exp.seeds}, ep)
        for ep in exp.presets:
            for p in ("phase_rule", "oracle"):
                if p in exp.fixed_policies:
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
                for sc in exp.noise_scenarios(p):
                    rows[(p, name, sc)] = estimates(cells, sources(exp, name, p), [sc])
        gen["noise"] = rows
    return gen
