"""Statistics over evaluated cells: a metric's mean and 95% CI over training seeds (or, with one seed,
over the pooled evaluation episodes)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..evaluate import mean_ci

# the metrics aggregated for every table, in table order (units: dB, unitless, per episode, ms)
METRICS = ("D_dB", "M_dB", "M_refined_dB", "M_heldout_dB", "reward", "recovery_fraction", "separation_violations",
           "latency_ms_per_decision")
#: recovery relative to the realistic setting's ceiling (the clairvoyant reference), where it is evaluated
CEILING_KEY = "recovery_vs_ceiling"
#: the share of UAVs a policy switches off (evaluate: weight < 0.01), where the cells carry it
OFF_KEY = "off_fraction"


@dataclass
class MetricEstimate:
    """A metric's mean and the half-width of its 95% CI; ``basis`` says what the CI is over: ``seeds``
    (``n_seeds`` >= 2 training seeds), ``episodes`` (one seed: the pooled evaluation episodes),
    ``swarms`` (the paper values) or ``none`` (no finite value)."""

    mean: float
    ci: float
    n_seeds: int
    basis: str


def _finite(v) -> bool:
    return v is not None and isinstance(v, (int, float)) and math.isfinite(float(v))


def cell_value(cell: dict, key: str) -> float:
    """Metric ``key`` of a cell's summary (nan when missing or not finite). The stored recovery fraction
    is the ratio of the cell's mean dB values (evaluate.recovery_fraction), not a mean of per-episode ratios."""
    v = cell["summary"].get(key)
    return float(v) if _finite(v) else float("nan")


def episode_values(cell: dict, key: str) -> list[float]:
    """The finite per-episode values of ``key`` in a cell (latency: the cell's one value)."""
    if key == "latency_ms_per_decision":
        return [cell_value(cell, key)]
    vals = [e.get(key) for e in cell["episodes"]]
    return [float(v) for v in vals if _finite(v)]


def aggregate(cells_by_seed: dict, key: str) -> MetricEstimate:
    """Mean and 95% CI of metric ``key`` over training seeds (each seed: the mean over its cells of the cell's
    episode mean); with one seed, over the pooled evaluation episodes of its cells. The recovery fraction of
    a cell is (D - D_static) / (D_oracle - D_static) of its mean dB values, left out (nan) where the oracle
    gains less than evaluate.MIN_GAP_DB over static (there is nothing to recover and the ratio is noise)."""
    per_seed, pooled = [], []
    for cells in cells_by_seed.values():
        vals = [v for v in (cell_value(c, key) for c in cells) if math.isfinite(v)]
        if not vals:
            continue
        per_seed.append(float(np.mean(vals)))
        for c in cells:
            pooled += episode_values(c, key)
    if not per_seed:
        return MetricEstimate(float("nan"), float("nan"), 0, "none")
    if len(per_seed) >= 2:
        m, ci = mean_ci(per_seed)
        return MetricEstimate(m, ci, len(per_seed), "seeds")
    m, ci = mean_ci(pooled)
    return MetricEstimate(m, ci, 1, "episodes")


def summarise(cells_by_seed: dict) -> dict:
    """{metric: MetricEstimate} for every metric of METRICS, CEILING_KEY where the cells carry it and OFF_KEY where
    every cell carries it."""
    out = {k: aggregate(cells_by_seed, k) for k in METRICS}
    if any(CEILING_KEY in c["summary"] for cells in cells_by_seed.values() for c in cells):
        out[CEILING_KEY] = aggregate(cells_by_seed, CEILING_KEY)
    if all(OFF_KEY in c["summary"] for cells in cells_by_seed.values() for c in cells):  # not a mean of some cells
        out[OFF_KEY] = aggregate(cells_by_seed, OFF_KEY)
    return out


def estimate_of(values) -> MetricEstimate:
    """Mean and 95% CI of plain values (such as one quantity over random swarms)."""
    m, ci = mean_ci(list(values))
    return MetricEstimate(m, ci, len(values), "swarms")
