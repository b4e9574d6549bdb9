"""The phasor-fit diagnostic (train/phasor_fit.py): how well the raw estimate and the Kalman filter predict each
UAV's true phasor over the hold (the auxiliary target of ``train.aux_phasor``)."""

import torch

from train import phasor_fit

torch.set_num_threads(1)


def test_the_filter_predicts_the_hold_phasor_better_than_the_raw_estimate():
    r = phasor_fit.fits("configs/mappo-realistic-8.yaml", envs=2, steps=phasor_fit.WARMUP + 12, seed=0)
    assert r["rows"] == 2 * 12 * 8  # envs x steps after the filters' start-up x UAVs
    assert 0.0 < r["target_var"] <= 1.0  # |z_i| <= 1: the variance of (Re, Im) summed is at most 1
    assert r["raw, best scale"] >= r["raw"]  # the least-squares scale can only improve the fit
    assert r["kalman"] > r["raw, best scale"] > 0.0, r


def test_same_arguments_same_numbers():
    a = phasor_fit.fits("configs/mappo-realistic-8.yaml", envs=2, steps=phasor_fit.WARMUP + 2, seed=3)
    assert a == phasor_fit.fits("configs/mappo-realistic-8.yaml", envs=2, steps=phasor_fit.WARMUP + 2, seed=3)
