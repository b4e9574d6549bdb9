"""The files of an experiment's output folder that a later sitting, or another machine, needs to resume it.

A comparison that spans several sittings (or moves between machines) only has to carry these: the
validated ``experiment.yaml``, every evaluated cell (``cells/**.json``, the oracle references included),
the console logs (``logs/*.log``), and per training run its ``config.yaml``, ``code_version.txt``,
``progress.csv`` and ``policy.pt``; an unfinished run also carries its checkpoints, so that it resumes
where it stopped. TensorBoard events, a finished run's checkpoints, figures and report.md are left out
(the report and figures are rewritten by the final pass).
"""

from __future__ import annotations

from pathlib import Path

from .runs import run_finished

RUN_FILES = ("config.yaml", "code_version.txt", "progress.csv", "policy.pt")


def resumable_files(out: Path) -> list[Path]:
    """Sorted paths (under ``out``) of the files needed to resume the experiment stored in ``out``."""
    out = Path(out)
    files = [out / "experiment.yaml"] if (out / "experiment.yaml").is_file() else []
    files += sorted((out / "cells").rglob("*.json")) if (out / "cells").is_dir() else []
    files += sorted((out / "logs").glob("*.log")) if (out / "logs").is_dir() else []
    for run in sorted(p for p in (out / "runs").glob("*") if p.is_dir()) if (out / "runs").is_dir() else []:
        files += [run / f for f in RUN_FILES if (run / f).is_file()]
        if not run_finished(run) and (run / "checkpoints").is_dir():
            files += sorted(p for p in (run / "checkpoints").glob("*.pt") if p.is_file())
    return files


__all__ = ["RUN_FILES", "resumable_files"]
