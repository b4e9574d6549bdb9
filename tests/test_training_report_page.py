"""docs/training.md's rendering (marl_vaa.report.training) on a page's numbers: no training."""

import json
import shutil
from pathlib import Path

from marl_vaa.report.training import write_training_doc

DOCS = Path(__file__).resolve().parent.parent / "docs"


def _summary(D, reward, rf):
    return {"D_dB": D, "D_dB_ci95": 0.1, "M_dB": 1.0, "M_dB_ci95": 0.1, "reward": reward, "reward_ci95": 0.1,
            "recovery_fraction": rf, "recovery_fraction_ci95": 0.01, "latency_ms_per_decision": 0.01}


def _results():
    ev = {"phase_rule": _summary(3.08, 1.504, 0.68), "mappo": _summary(3.03, 1.522, 0.67),
          "ppo_la": _summary(3.26, 0.014, 0.70)}
    mappo = [{"env_steps": 100000, "wall_time_s": 120, "D_dB": 0.0},
             {"env_steps": 110000, "wall_time_s": 130, "D_dB": 0.0},
             {"env_steps": 118400, "wall_time_s": 143, "D_dB": 10.0},
             {"env_steps": 256000, "wall_time_s": 302, "D_dB": 10.0}]
    ss = [{"env_steps": 39600, "wall_time_s": 237.6, "D_dB": 2.70}]
    return {"paper-8": {"eval": ev, "train": {"mappo": {"env_steps": 256000, "wall_time_s": 302}},
                        "curves": {"mappo": mappo}, "supersuit_ppo_curve": ss}}


def _render(tmp_path, threads, with_json=True):
    if with_json:
        for f in ("time_to_target.json", "reliability.json"):
            shutil.copy(DOCS / f, tmp_path / f)
    page = tmp_path / "training.md"
    write_training_doc(_results(), "python train/training_report.py", 20, 5, threads, page, 5, 1.5)
    return page.read_text()


def test_page_lines_are_the_committed_pages_wording(tmp_path):
    text = _render(tmp_path, 2)
    committed = (DOCS / "training.md").read_text()
    for line in text.splitlines():
        if line.startswith(("- MAPPO against", "- PPO-LA:", "- Time to phase-rule-level D")):
            assert line in committed, line
    for word in ("**met**", "**missed**", "stretch", "Target"):
        assert word not in text
    ttt = json.loads((DOCS / "time_to_target.json").read_text())
    assert f"{ttt['eval_episodes']} held-out episodes" in text


def test_thread_note_only_with_more_than_one_thread(tmp_path):
    two = _render(tmp_path, 2)
    assert "It was measured with 2 torch threads per process" in two
    assert "about 7x (MAPPO) and 11x (PPO-LA) slower at a load average of about 9" in two
    assert "(5 min recurrent, 1.5 min SB3)" in two
    assert "not comparable" not in _render(tmp_path, 1)


def test_without_the_other_pages_json_the_lines_name_no_numbers_from_them(tmp_path):
    text = _render(tmp_path, 2, with_json=False)
    assert "several times slower" in text
    assert "measures it differently, with deterministic evaluations)" in text
