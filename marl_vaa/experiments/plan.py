"""What an experiment asks for: the policies and their sources, and every cell each table needs.

The planner only lists work; :mod:`marl_vaa.experiments.runner` does it and
:mod:`marl_vaa.experiments.tables` reads the results back.
"""

from __future__ import annotations

from pathlib import Path

from .cells import Source
from .spec import Experiment, Scenario


def policies(exp: Experiment, preset: str | None = None) -> list[str]:
    """Every compared policy: the learned algorithms, the variants, then the fixed policies (with
    ``preset``: those compared on it)."""
    names = exp.learned() + list(exp.fixed_policies)
    return names if preset is None else [n for n in names if exp.on_preset(n, preset)]


def sources(exp: Experiment, name: str, preset: str) -> dict:
    """{seed: source} of a policy on ``preset``: ``{None: name}`` for a fixed policy, one main-run
    RunSpec per training seed for a learned one ({} where the policy is not compared on ``preset``)."""
    if not exp.on_preset(name, preset):
        return {}
    if name not in exp.learned():
        return {None: name}
    return {s: exp.run_spec(name, preset, s) for s in exp.seeds_of(name, preset)}


def cross_wind_sources(exp: Experiment, preset: str, train_wind) -> dict:
    """{seed: RunSpec} of the cross-wind runs trained on ``train_wind`` (None: the main runs)."""
    return {s: exp.run_spec(exp.cross_wind["policy"], preset, s, train_wind) for s in exp.cross_wind["seeds"]}


def consensus_cells(exp: Experiment, preset: str) -> list[tuple[Source, Scenario]]:
    """The consensus sweep's cells of ``preset``: each sweep policy on every (rounds, range) scenario."""
    if preset not in exp.consensus_presets():
        return []
    out = []
    for name in exp.consensus["policies"]:
        for r in exp.consensus["comm_range"]:
            out += [(src, sc) for src in sources(exp, name, preset).values() for _, sc in exp.consensus_scenarios(preset, r)]
    return out


def preset_cells(exp: Experiment, preset: str) -> list[tuple[Source, Scenario]]:
    """Every cell of ``preset`` that needs no other preset's runs: the main grid of every policy, the
    noise scenarios of the noise policies, the cross-wind cells and the consensus sweep (in that order,
    without repeats)."""
    out = []
    for p in policies(exp, preset):
        out += [(src, sc) for src in sources(exp, p, preset).values() for sc in exp.grid(preset)]
    if exp.noise and exp.noise_policies:
        for name in exp.noise_policies:
            out += [(src, sc) for src in sources(exp, name, preset).values() for sc in exp.noise_scenarios(preset)]
    cw = exp.cross_wind
    if cw and preset in cw["presets"]:
        for tw in [None] + list(cw["winds"]):
            out += [(src, sc) for src in cross_wind_sources(exp, preset, tw).values() for sc in exp.ref_scenarios(preset)]
    out += consensus_cells(exp, preset)
    return list(dict.fromkeys(out))


def cross_size_pairs(exp: Experiment) -> list[tuple[str, str, str]]:
    """(policy, trained on, evaluated on) of the cross-size study, native pairs included, in group order."""
    out = []
    for a in exp.cross_size_policies:
        for g in exp.cross_size_groups:
            out += [(a, tp, ep) for tp in g for ep in g if exp.on_preset(a, tp)]
    return list(dict.fromkeys(out))


def cross_size_cells(exp: Experiment) -> list[tuple[Source, Scenario]]:
    """The cross-size cells: each cross-size policy trained on one preset, run on every preset of its
    group at the reference speed (the native ones are main-grid cells)."""
    if not exp.cross_size:
        return []
    out = [(src, sc) for a, tp, ep in cross_size_pairs(exp) for src in sources(exp, a, tp).values()
           for sc in exp.ref_scenarios(ep)]
    return list(dict.fromkeys(out))


def plan_text(exp: Experiment) -> str:
    """The runs and cell counts of an experiment, one line each (``marl-vaa compare --plan``)."""
    runs = exp.runs()
    n_cells = sum(len(sources(exp, n, p)) * len(exp.grid(p)) for p in exp.presets for n in policies(exp, p))
    n_all = len({c for p in exp.presets for c in preset_cells(exp, p)} | set(cross_size_cells(exp)))
    motions = ", ".join(exp.motions) if exp.motions else "the base motion"
    lines = [f"experiment {exp.name}: {len(runs)} training runs, {n_cells} main evaluation cells ({motions}; "
             f"{exp.episodes} episodes, {exp.refined_episodes} refined), {n_all - n_cells} more generalisation cells"]
    for p in exp.presets:
        n_p = len(preset_cells(exp, p))
        lines.append(f"  {p}: {sum(r.preset == p for r in runs)} runs, {n_p} cells")
    for spec in runs:
        b = exp.train_config(spec, Path("out") / exp.name).train
        lines.append(f"  {spec.label}: max_wall_time_s={b.get('max_wall_time_s')}, total_env_steps={b.get('total_env_steps')}")
    return "\n".join(lines)


__all__ = ["policies", "sources", "cross_wind_sources", "consensus_cells", "preset_cells", "cross_size_pairs",
           "cross_size_cells", "plan_text"]
