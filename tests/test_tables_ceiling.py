"""Recovery relative to the clairvoyant ceiling in the comparison's tables."""

import math

from marl_vaa.experiments import tables
from marl_vaa.experiments.stats import CEILING_KEY


def _cell(d, static, n=3):
    eps = [{"D_dB": d + 0.1 * (i - 1), "static_D_dB": static} for i in range(n)]
    return {"summary": {"D_dB": d, "static_D_dB": static}, "episodes": eps}


class _Cells:
    def __init__(self, cells):
        self.cells = cells

    def get(self, src, sc):
        return self.cells[(src, sc)]


def test_recovery_against_the_ceiling_uses_the_same_scenario_and_episodes():
    c = tables.with_ceiling(_cell(1.0, -1.0), _cell(3.0, -1.0))
    assert math.isclose(c["summary"][CEILING_KEY], 0.5)
    assert [round(e[CEILING_KEY], 4) for e in c["episodes"]] == [round(1.9 / 3.9, 4), 0.5, round(2.1 / 4.1, 4)]
    flat = tables.with_ceiling(_cell(1.0, -1.0), _cell(-1.0, -1.0))  # the ceiling gains nothing: undefined
    assert math.isnan(flat["summary"][CEILING_KEY])


def test_estimates_carry_the_ceiling_column_only_when_asked():
    cells = _Cells({("p", "a"): _cell(1.0, -1.0), ("p", "b"): _cell(2.0, -1.0),
                    ("clairvoyant", "a"): _cell(3.0, -1.0), ("clairvoyant", "b"): _cell(2.0, -1.0)})
    est = tables.estimates(cells, {None: "p"}, ["a", "b"], "clairvoyant")
    assert est[CEILING_KEY].basis == "episodes" and abs(est[CEILING_KEY].mean - 0.75) < 0.01
    assert CEILING_KEY not in tables.estimates(cells, {None: "p"}, ["a", "b"])
