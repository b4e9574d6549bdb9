"""Learning-curve diagnostics: means per env-step mark, tables, figure, CLI errors."""

import math

import pytest

from marl_vaa.report import diagnostics


def _rows(n=10):
    return [{"env_steps": 100.0 * (i + 1), "D_dB": float(i), "recovery_fraction": 0.1 * i, "entropy": -float(i),
             "approx_kl": 0.02, "explained_variance": float("nan"), "action_std": 0.2} for i in range(n)]


def test_marks_average_each_interval():
    m = diagnostics.at_marks(_rows(), 2)
    assert [r["env_steps"] for r in m] == [500, 1000]
    assert m[0]["D_dB"] == 2.0 and m[1]["D_dB"] == 7.0 and math.isnan(m[0]["explained_variance"])
    assert diagnostics.at_marks([], 3) == []


def test_table_figure_and_cli(tmp_path):
    md = diagnostics.markdown({"run": _rows()}, 2)
    assert "**run** (1,000 env steps, 10 updates)" in md and "| 500 | 2.000 | 0.200 | -2.000 | 0.020 | nan | 0.200 |" in md
    run = tmp_path / "r"
    run.mkdir()
    keys = list(_rows()[0])
    (run / "progress.csv").write_text(",".join(keys) + "\n" + "\n".join(",".join(str(r[k]) for k in keys)
                                                                          for r in _rows()) + "\n")
    diagnostics.main([str(run), "--marks", "2", "--markdown", str(tmp_path / "d.md"), "--png", str(tmp_path / "d.png")])
    assert "| 1,000 | 7.000 |" in (tmp_path / "d.md").read_text()
    assert (tmp_path / "d.png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(SystemExit):
        diagnostics.main([str(tmp_path / "missing")])
    with pytest.raises(SystemExit):
        diagnostics.main([str(run), "--label", "a", "--label", "b"])
