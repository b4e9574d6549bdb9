"""Copy a finished comparison (``marl-vaa compare``) into the docs: figures, config and report.

    python train/publish_report.py out/paper docs/results.md [--assets docs/results/paper]

Everything in ``docs/results.md`` above the marker line ``<!-- report: generated below -->`` is
kept (the hand-written summary); everything below it is replaced by ``out/paper/report.md``, with
its links ``figures/x.png`` rewritten to point at the copies under ``--assets`` (which also gets
``experiment.yaml`` and any console logs in ``out/paper/logs/*.log``). The headline table
for the README is printed (the overall table of each preset), so the README can be updated from the
same numbers.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from marl_vaa.runio import atomic_write_text  # noqa: E402

MARKER = "<!-- report: generated below by train/publish_report.py; do not edit below this line -->"


def publish(out: Path, doc: Path, assets: Path) -> str:
    report = out / "report.md"
    if not report.is_file():
        raise SystemExit(f"publish_report: {report} does not exist; run marl-vaa compare first (without --presets)")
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
    """The 'Overall' tables of the report, one per preset."""
    out, keep = [], False
    for line in body.splitlines():
        if line.startswith("### Overall"):
            keep = True
        elif keep and (line.startswith(("#", "!", "Episodes per cell"))):
            keep = False
        if keep:
            out.append(line)
    return "\n".join(out)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("out", type=Path, help="the comparison's output folder (with report.md and figures/)")
    p.add_argument("doc", type=Path, help="the markdown page to write (docs/results.md)")
    p.add_argument("--assets", type=Path, default=None, help="where figures go (default docs/results/<out name>)")
    a = p.parse_args(argv)
    assets = a.assets or a.doc.parent / "results" / a.out.name
    body = publish(a.out, a.doc, assets)
    print(headline(body))


if __name__ == "__main__":
    main()
