"""The phasor-fit diagnostic (train/phasor_fit.py): how well the raw estimate and the Kalman filter predict each
UAV's true phasor over the hold (the auxiliary target of ``train.aux_phasor``)."""

import pytest
import torch

from train import phasor_fit

torch.set_num_threads(1)


def test_the_filter_predicts_the_hold_phasor_better_than_the_raw_estimate():
    r = phasor_fit.fits("configs/mappo-realistic-8.yaml", envs=2, steps=phasor_fit.WARMUP + 12, seed=0)
    assert r["rows"] == 2 * 12 * 8  # envs x steps after the filters' start-up x UAVs
    assert 0.0 < r["target_var"] <= 1.0  # |z_i| <= 1: the variance of (Re, Im) summed is at most 1
    assert r["raw, best scale"] >= r["raw"]  # the least-squares scale can only improve the fit
    assert r["kalman, best scale"] >= r["kalman"]
    assert r["kalman"] > r["raw, best scale"] > 0.0, r


def test_same_arguments_same_numbers():
    a = phasor_fit.fits("configs/mappo-realistic-8.yaml", envs=2, steps=phasor_fit.WARMUP + 2, seed=3)
    assert a == phasor_fit.fits("configs/mappo-realistic-8.yaml", envs=2, steps=phasor_fit.WARMUP + 2, seed=3)


def test_the_rotated_target_with_the_shared_phasor():
    r = phasor_fit.fits("configs/mappo-realistic-8.yaml", envs=2, steps=phasor_fit.WARMUP + 6, seed=1, shared="phasor")
    c = phasor_fit.fits("configs/mappo-realistic-8.yaml", envs=2, steps=phasor_fit.WARMUP + 6, seed=1)
    assert r["rows"] == c["rows"] == 2 * 6 * 8
    assert r["target_var"] != c["target_var"]  # another target: z_i rotated by the swarm's phase over the hold
    assert all(r[f"{k}, best scale"] >= r[k] for k in ("raw", "kalman"))
    e = phasor_fit.fits("configs/mappo-realistic-8.yaml", envs=2, steps=phasor_fit.WARMUP + 6, seed=1, shared="phasor",
                        frame="estimate")
    # rotating target and prediction by the same psi_hat_i keeps every error: only the targets' variance differs
    assert 1 - e["kalman"] == pytest.approx((1 - c["kalman"]) * c["target_var"] / e["target_var"], rel=1e-6)


def test_unknown_sharing_is_refused():
    with pytest.raises(ValueError, match="shared must be 'centroid' or 'phasor'"):
        phasor_fit.fits("configs/mappo-realistic-8.yaml", envs=1, steps=1, seed=0, shared="mean")
    with pytest.raises(ValueError, match="frame must be one of swarm, estimate"):
        phasor_fit.fits("configs/mappo-realistic-8.yaml", envs=1, steps=1, seed=0, shared="phasor", frame="true")


def test_config_overrides_reach_the_env():
    """--set overrides the config's env like marl-vaa train --set; a bad value is one line naming it."""
    hold = phasor_fit.fits("configs/mappo-realistic-8.yaml", envs=2, steps=phasor_fit.WARMUP + 2, seed=3)
    drift = phasor_fit.fits("configs/mappo-realistic-8.yaml", envs=2, steps=phasor_fit.WARMUP + 2, seed=3,
                            sets=("env.motion=drift", "env.wind=shear", "env.wind_params={}"))
    assert drift["rows"] == hold["rows"] and drift["target_var"] != hold["target_var"]
    with pytest.raises(SystemExit, match=r"phasor_fit.py: .*motion"):
        phasor_fit.main(["--config", "configs/mappo-realistic-8.yaml", "--steps", "21", "--set", "env.motion=nope"])


def test_the_actor_network_learns_the_target_by_regression():
    """--learn: the actor's network trained on the target alone fits held-out swarms better than predicting its
    mean (R^2 > 0) and better with more epochs; the filter's fit is scored on the same held-out swarms."""
    kw = dict(envs=4, steps=phasor_fit.WARMUP + 30, seed=2)
    r = phasor_fit.learned_fit("configs/mappo-realistic-8.yaml", epochs=(1, 15), hidden=16, **kw)
    assert set(r) == {1, 15, "kalman"}
    assert r[15] > max(r[1], 0.0), r
    held_out = phasor_fit.fits("configs/mappo-realistic-8.yaml", envs=4, steps=phasor_fit.WARMUP + 30, seed=3)
    assert r["kalman"] == pytest.approx(held_out["kalman"], rel=1e-9)
    assert r == phasor_fit.learned_fit("configs/mappo-realistic-8.yaml", epochs=(1, 15), hidden=16, **kw)
    d = phasor_fit.rollout("configs/mappo-realistic-8.yaml", 4, phasor_fit.WARMUP + 30, 2)  # the CLI's one rollout
    assert r == phasor_fit.learned_fit("configs/mappo-realistic-8.yaml", epochs=(1, 15), hidden=16, train=d, **kw)
    assert phasor_fit.fits_of(d) == phasor_fit.fits("configs/mappo-realistic-8.yaml", **kw)


def test_bad_epochs_are_one_line():
    with pytest.raises(SystemExit, match=r"--epochs must be comma-separated positive integers, got '0,x'"):
        phasor_fit.main(["--learn", "--epochs", "0,x"])


def test_window_and_steps_are_checked_before_any_rollout():
    with pytest.raises(SystemExit, match=r"phasor_fit.py: window must be 0 .* got 1"):
        phasor_fit.main(["--learn", "--window", "1"])
    with pytest.raises(SystemExit, match=r"phasor_fit.py: steps must exceed the 20 start-up steps left out, got 20"):
        phasor_fit.main(["--steps", "20"])
    with pytest.raises(SystemExit, match=r"phasor_fit.py: --chunk must be an integer >= 1, got 0"):
        phasor_fit.main(["--learn", "--chunk", "0"])
    with pytest.raises(SystemExit, match=r"phasor_fit.py: --minibatches must be an integer >= 1, got 0"):
        phasor_fit.main(["--learn", "--minibatches", "0"])


def test_minibatches_reach_the_regression(capsys):
    """--minibatches: the CLI's fit is learned_fit's with that many minibatches of UAV rows (another fit than
    the default 4), and the printed line says so."""
    args = ["--config", "configs/mappo-realistic-8.yaml", "--envs", "2", "--steps", str(phasor_fit.WARMUP + 10),
            "--seed", "2", "--learn", "--hidden", "8", "--epochs", "2"]
    kw = dict(envs=2, steps=phasor_fit.WARMUP + 10, seed=2, hidden=8, epochs=(2,))
    r8 = phasor_fit.learned_fit("configs/mappo-realistic-8.yaml", minibatches=8, **kw)
    assert r8 != phasor_fit.learned_fit("configs/mappo-realistic-8.yaml", **kw)
    phasor_fit.main(args + ["--minibatches", "8"])
    out = capsys.readouterr().out
    assert "8 minibatches" in out and f"epoch 2: R^2 {r8[2]:.3f}" in out


def test_the_windowed_network_learns_too():
    r = phasor_fit.learned_fit("configs/mappo-realistic-8.yaml", envs=4, steps=phasor_fit.WARMUP + 30, seed=2,
                               epochs=(1, 15), hidden=16, window=3)
    assert r[15] > max(r[1], 0.0), r
