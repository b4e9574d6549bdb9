"""The README's main-job commands run end to end (tiny budgets)."""

import torch

from marl_vaa.demo import run_demo
from marl_vaa.quickstart import run

torch.set_num_threads(1)


def test_demo_prints_table_and_writes_png(tmp_path, capsys):
    res = run_demo("paper-8", out_dir=str(tmp_path), seed=0, every=5, max_cycles=10,
                   sampler_params={"n_points": 256, "antipodal": True})
    out = capsys.readouterr().out
    assert "static" in out and "phase_rule" in out and "oracle" in out
    assert (tmp_path / "beam_before_after.png").stat().st_size > 10_000
    assert (tmp_path / "d_m_over_time.png").stat().st_size > 10_000
    # the table's last row is the figure's "after" beam: same numbers, printed
    for name, r in res.items():
        f = r["final"]
        assert f"{f['D_dB']:8.2f} / {f['M_dB']:6.2f} ({f['active']:>2})" in out.split("end of the episode")[0]
        assert len(r["t"]) == len(r["D_dB"]) == len(r["active"]) == 10
    # the oracle is the upper bound of D at every step
    for d_o, d_s, d_r in zip(res["oracle"]["D_dB"], res["static"]["D_dB"], res["phase_rule"]["D_dB"]):
        assert d_o >= max(d_s, d_r) - 1e-3


def _small(q, monkeypatch):
    real = q.load_train_config

    def small(path, sets):  # a few seconds of training, short episodes
        return real(path, sets=sets + ["train.num_envs=2", "train.rollout_steps=10", "train.bptt_chunk=5",
                                       "train.epochs=1", "env.max_cycles=10",
                                       "env.sampler_params={n_points: 256, antipodal: true}"])

    monkeypatch.setattr(q, "load_train_config", small)


def test_quickstart_trains_both_wirings_and_evaluates(tmp_path, capsys, monkeypatch):
    import marl_vaa.quickstart as q

    _small(q, monkeypatch)
    summaries = run(env_steps=40, episodes=2, out=str(tmp_path), refined_episodes=0, progress=False)
    assert set(summaries) == {"static", "phase_rule", "oracle", "mappo", "ppo_la"}
    assert (tmp_path / "quickstart.png").exists()
    assert (tmp_path / "runs" / "mappo" / "policy.pt").exists() and (tmp_path / "runs" / "ppo_la" / "policy.pt").exists()
    assert summaries["oracle"]["D_dB"] >= summaries["static"]["D_dB"]
    out = capsys.readouterr().out
    assert "recovery" in out and "env-steps/s" in out and "stopped: env-step budget reached" in out
    assert torch.get_num_threads() == 1
    for algo in ("mappo", "ppo_la"):
        t = summaries[algo]["training"]
        assert t["env_steps"] == 40 and t["env_steps_per_s"] > 0
        # 40 env steps learn nothing: the warning must say so (and must not when recovery is real)
        assert t["undertrained"] == (not summaries[algo]["recovery_fraction"] >= q.UNDERTRAINED_RECOVERY)
        assert (f"undertrained: {algo} recovers" in out) == t["undertrained"]
    # a second run reuses the finished runs; other settings are refused; --overwrite trains again
    run(env_steps=40, episodes=2, out=str(tmp_path), refined_episodes=0, progress=False)
    out = capsys.readouterr().out
    assert "reusing the finished run" in out and "replacing the earlier evaluations" not in out
    # other held-out episodes replace its own evaluations, and it says so
    run(env_steps=40, episodes=3, out=str(tmp_path), refined_episodes=0, progress=False)
    out = capsys.readouterr().out
    assert "replacing the earlier evaluations in" in out and "static on " in out and "2 episodes" in out
    assert "(this run: 3 episodes)" in out
    import pytest

    with pytest.raises(ValueError, match=r"other settings \(differs in train.total_env_steps\): pass --overwrite"):
        run(env_steps=60, episodes=2, out=str(tmp_path), refined_episodes=0, progress=False)
    run(env_steps=60, episodes=2, out=str(tmp_path), refined_episodes=0, progress=False, overwrite=True)
    assert summaries is not None and "training for 60 env steps" in capsys.readouterr().out


def test_quickstart_wall_time_cap_is_reported(tmp_path, capsys, monkeypatch):
    import marl_vaa.quickstart as q

    _small(q, monkeypatch)
    s = run(env_steps=10_000_000, minutes=1e-4, episodes=2, out=str(tmp_path), refined_episodes=0, progress=False)
    out = capsys.readouterr().out
    assert "stopped: wall-time cap 0.006 s before the env-step budget" in out
    assert s["mappo"]["training"]["env_steps"] < 10_000_000
