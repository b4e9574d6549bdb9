"""Text shared by every report: the one ``mean ± CI`` formatter, the provenance header and the notes
that say each table's unit and which direction is better."""

from __future__ import annotations

import math
import os
import platform
from datetime import date
from typing import Optional

# which way each reported quantity is better, and its unit (docs/model.md sections 2-4)
METRIC_NOTES = {
    "D_dB": "D: directivity toward the base station (BS), dB, higher is better",
    "M_dB": "M: maximum sidelobe level relative to the beam toward the BS, dB, lower is better; M > 0 dB means "
            "a sidelobe stronger than the beam toward the BS",
    "reward": "reward: the training reward per step (unitless), higher is better",
    "recovery_fraction": "recovery fraction: (D - D_static) / (D_oracle - D_static), unitless, 0 = no recovery, "
                         "1 = the oracle's D, higher is better",
    "recovery_vs_ceiling": "recovery vs clairvoyant: (D - D_static) / (D_clairvoyant - D_static), unitless, 1 = the "
                           "clairvoyant ceiling (every true future position over the hold), higher is better",
    "separation_violations": "separation violations: UAV pairs closer than d_min per episode, lower is better",
    "off_fraction": "UAVs switched off: the share of UAVs with a weight below 0.01 (the phase rule switches off "
                    "those with cos delta <= 0; near 1 the swarm is silent and D falls toward -30 dB)",
    "latency_ms_per_decision": "latency: ms per decision of the whole swarm, lower is better",
}


def format_mean_ci(mean: Optional[float], ci: Optional[float] = None, digits: int = 2, mark: str = "") -> str:
    """``"m ± ci"`` with ``digits`` decimals (``"m"`` when the CI is missing or not finite, ``"n/a"`` when
    the mean is); ``mark`` (such as ``"†"``) is appended. The one mean-and-CI format of the project."""
    if mean is None or not isinstance(mean, (int, float)) or not math.isfinite(float(mean)):
        return "n/a"
    s = f"{float(mean):.{digits}f}"
    if ci is not None and isinstance(ci, (int, float)) and math.isfinite(float(ci)):
        s += f" ± {float(ci):.{digits}f}"
    return s + mark


def provenance(command: str, torch_threads: Optional[int] = None, when: Optional[str] = None) -> str:
    """``Produced by `command` on <date> (<cores> CPU cores, <machine>, Python x, torch y, T torch
    thread(s), CPU).``: the header line of every generated page."""
    import torch

    threads = f", {torch_threads} torch thread(s)" if torch_threads else ""
    return (f"Produced by `{command}` on {when or date.today().isoformat()} ({os.cpu_count()} CPU cores, "
            f"{platform.machine()}, Python {platform.python_version()}, torch {torch.__version__}{threads}, CPU).")


def metric_notes(keys) -> str:
    """One sentence naming the unit and the better direction of each of ``keys`` (METRIC_NOTES)."""
    return "Units and direction: " + "; ".join(METRIC_NOTES[k] for k in keys if k in METRIC_NOTES) + "."
