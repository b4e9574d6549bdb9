"""Copy a finished comparison (``marl-vaa compare``) into the docs: figures, config and report.

Everything in the doc above the marker line ``MARKER`` is kept (the hand-written summary); everything
below it is replaced by ``<out>/report.md``, with its links ``figures/x.png`` rewritten to point at
the copies under ``assets`` (which also gets ``experiment.yaml`` and any console logs in
``<out>/logs/*.log``). :func:`headline` gives the overall table of each preset, for the README.
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

from ..runio import atomic_write_text

MARKER = "<!-- report: generated below by train/publish_report.py; do not edit below this line -->"


def publish(out: Path, doc: Path, assets: Path) -> str:
    """Copy ``out``'s figures, config and logs to ``assets`` and its report.md into ``doc`` below MARKER
    (keeping what is above it); returns the report body as written. Raises FileNotFoundError without a report."""
    report = out / "report.md"
    if not report.is_file():
        raise FileNotFoundError(f"{report} does not exist; run marl-vaa compare first (without --presets)")
    assets.mkdir(parents=True, exist_ok=True)
    for png in sorted((out / "figures").glob("*.png")):
        shutil.copy2(png, assets / png.name)
    logs = sorted((out / "logs").glob("*.log"))  # the console logs of the invocations, if they were kept there
    if logs:
        (assets / "logs").mkdir(exist_ok=True)
        for log in logs:
            shutil.copy2(log, assets / "logs" / log.name)
    if (out / "experiment.yaml").is_file():
        shutil.copy2(out / "experiment.yaml", assets / "experiment.yaml")
    link = os.path.relpath(assets, doc.parent).replace(os.sep, "/")
    body = report.read_text()
    body = re.sub(r"(\]\()figures/", rf"\g<1>{link}/", body)
    body = re.sub(r"(\[)figures/", rf"\g<1>{link}/", body)
    body = body.replace("`experiment.yaml` beside this file", f"`{link}/experiment.yaml`")
    body = re.sub(r"^# ", "## ", body, count=1, flags=re.M)  # the report's title becomes a section
    head = doc.read_text().split(MARKER)[0].rstrip() + "\n\n" if doc.is_file() else "# Results\n\n"
    atomic_write_text(doc, head + MARKER + "\n\n" + body)
    return body


def headline(body: str) -> str:
    """The 'Overall' tables of the report, one per preset and motion (each heading names them), without
    their notes."""
    out, keep = [], False
    for line in body.splitlines():
        if line.startswith("### Overall"):
            keep = True
        elif keep and (line.startswith(("#", "!", "Episodes per cell", "Units and direction", "<a id="))):
            keep = False
        if keep:
            out.append(line)
    return "\n".join(out)
