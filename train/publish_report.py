"""Copy a finished comparison (marl-vaa compare) into the docs: figures, config and report.

    python -m train.publish_report out/comparison docs/results.md [--assets docs/results/comparison]

Everything in docs/results.md above the marker line is kept (the hand-written summary); everything
below it is replaced by out/comparison/report.md with its figure links pointing at the copies under
--assets. The headline tables for the README (the overall table of each preset) are printed, so
the README can be updated from the same numbers. The work is done by marl_vaa.report.publish.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from marl_vaa.report.publish import MARKER, headline, publish

__all__ = ["MARKER", "headline", "publish", "main"]


def main(argv=None) -> None:
    first, rest = __doc__.split("\n\n", 1)
    p = argparse.ArgumentParser(prog="python -m train.publish_report", description=first, epilog=rest,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", type=Path, help="the comparison's output folder (with report.md and figures/)")
    p.add_argument("doc", type=Path, help="the markdown page to write, such as docs/results.md")
    p.add_argument("--assets", type=Path, default=None,
                   help="where figures, config and logs go (default: docs/results/<out folder name> beside the doc)")
    a = p.parse_args(argv)
    assets = a.assets or a.doc.parent / "results" / a.out.name
    try:
        body = publish(a.out, a.doc, assets)
    except FileNotFoundError as e:
        raise SystemExit(f"publish_report: {e}") from None
    print(headline(body))


if __name__ == "__main__":
    main()
