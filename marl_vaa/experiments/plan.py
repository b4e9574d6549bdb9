"""What an experiment asks for: the policies and their sources, and every cell each table needs.

The planner only lists work; :mod:`marl_vaa.experiments.runner` does it and
:mod:`marl_vaa.experiments.tables` reads the results back.
"""

from __future__ import annotations

from pathlib import Path

from .cells import Source
from .spec import CROSS_SIZE_ALGOS, CROSS_WIND_ALGO, FIXED_POLICIES, Experiment, RunSpec, Scenario


def policies(exp: Experiment) -> list[str]:
    """Every compared policy: the learned algorithms, then the fixed policies."""
    return list(exp.algos) + list(exp.fixed_policies)


def sources(exp: Experiment, name: str, preset: str) -> dict:
    """{seed: source} of a policy on ``preset``: ``{None: name}`` for a fixed policy, one main-run
    RunSpec per training seed for a learned one."""
    if name in exp.fixed_policies or name in FIXED_POLICIES:
        return {None: name}
    return {s: RunSpec(name, preset, s) for s in exp.seeds}


def cross_wind_sources(exp: Experiment, preset: str, train_wind) -> dict:
    """{seed: RunSpec} of the cross-wind runs trained on ``train_wind`` (None: the main runs)."""
    return {s: RunSpec(CROSS_WIND_ALGO, preset, s, train_wind) for s in exp.cross_wind["seeds"]}


def preset_cells(exp: Experiment, preset: str) -> list[tuple[Source, Scenario]]:
    """Every cell of ``preset`` that needs no other preset's runs: the main grid of every policy, the
    noise scenarios of the noise policies and the cross-wind cells (in that order, without repeats)."""
    out = []
    for p in policies(exp):
        out += [(src, sc) for src in sources(exp, p, preset).values() for sc in exp.grid(preset)]
    if exp.noise and exp.noise_policies:
        for name in exp.noise_policies:
            out += [(src, sc) for src in sources(exp, name, preset).values() for sc in exp.noise_scenarios(preset)]
    cw = exp.cross_wind
    if cw and preset in cw["presets"]:
        for tw in [None] + list(cw["winds"]):
            out += [(src, sc) for src in cross_wind_sources(exp, preset, tw).values() for sc in exp.ref_scenarios(preset)]
    return list(dict.fromkeys(out))


def cross_size_cells(exp: Experiment) -> list[tuple[Source, Scenario]]:
    """The cross-size cells: each cross-size algorithm trained on one preset, run on every preset at the
    reference speed (the native ones are main-grid cells)."""
    if not exp.cross_size:
        return []
    out = [(RunSpec(a, tp, s), sc) for a in CROSS_SIZE_ALGOS for tp in exp.presets for ep in exp.presets
           for s in exp.seeds for sc in exp.ref_scenarios(ep)]
    return list(dict.fromkeys(out))


def plan_text(exp: Experiment) -> str:
    """The runs and cell counts of an experiment, one line each (``marl-vaa compare --plan``)."""
    runs = exp.runs()
    n_cells = 0
    for p in exp.presets:
        n_pol = len(exp.algos) * len(exp.seeds) + len(exp.fixed_policies)
        n_cells += n_pol * len(exp.grid(p))
    lines = [f"experiment {exp.name}: {len(runs)} training runs, ~{n_cells} main evaluation cells "
             f"({exp.episodes} episodes, {exp.refined_episodes} refined) + generalisation cells"]
    for spec in runs:
        b = exp.train_config(spec, Path("out") / exp.name).train
        lines.append(f"  {spec.label}: max_wall_time_s={b.get('max_wall_time_s')}, total_env_steps={b.get('total_env_steps')}")
    return "\n".join(lines)
