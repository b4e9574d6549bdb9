"""A learning curve read at a few marks: for every run, the mean of one progress.csv column over the ``--window``
updates up to each mark (in env steps), as the training tables of docs/training.md quote them.

    python train/curve_marks.py RUN_DIR [RUN_DIR ...] --marks 100000,200000,300000,400000 [--key D_dB] [--window 10]

Prints one line per run: its name, its last env step and the values at the marks ("-" where the run has not
reached a mark), separated by " / ". D_dB, M_dB are in dB (sampled training actions).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from marl_vaa.artifacts import read_progress  # noqa: E402


def marks_of(rows: list[dict], marks: list[int], key: str = "D_dB", window: int = 10) -> list[float]:
    """Mean of ``key`` over the last ``window`` rows with env_steps <= each mark; nan where no row reaches the mark
    (the last row before it is more than one update short of it)."""
    out = []
    step = [r["env_steps"] for r in rows]
    per_update = step[1] - step[0] if len(step) > 1 else float("inf")
    for m in marks:
        sel = [r[key] for r, s in zip(rows, step) if s <= m][-window:]
        reached = bool(sel) and max(s for s in step if s <= m) > m - per_update
        out.append(sum(sel) / len(sel) if reached else math.nan)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="run folders holding progress.csv")
    ap.add_argument("--marks", required=True, help="comma-separated env steps, e.g. 100000,200000")
    ap.add_argument("--key", default="D_dB", help="progress.csv column (default D_dB)")
    ap.add_argument("--window", type=int, default=10, help="updates averaged up to each mark (default 10)")
    a = ap.parse_args(argv)
    try:
        marks = [int(m) for m in a.marks.split(",")]
    except ValueError:
        print(f"error: --marks must be comma-separated integers (env steps), got {a.marks!r}", file=sys.stderr)
        return 2
    if a.window < 1:
        print(f"error: --window must be >= 1, got {a.window}", file=sys.stderr)
        return 2
    for run in a.runs:
        rows = read_progress(run)
        if not rows:
            print(f"error: {run} has no progress.csv", file=sys.stderr)
            return 2
        if a.key not in rows[0]:
            print(f"error: {run}/progress.csv has no column {a.key!r}; allowed: {', '.join(rows[0])}", file=sys.stderr)
            return 2
        vals = marks_of(rows, marks, a.key, a.window)
        text = " / ".join("-" if math.isnan(v) else f"{v:.2f}" for v in vals)
        print(f"{Path(run).name} {int(rows[-1]['env_steps'])} {text}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
