"""The swarm's Kalman filters (estimation.SwarmTracker) and the filtered-phase observation features."""

import pickle

import pytest
import torch

from marl_vaa.algos.policies import make_policy
from marl_vaa.config import load_env_config
from marl_vaa.core import FILTER_FEATURES, SwarmCore
from marl_vaa.envs import SwarmVectorEnv
from marl_vaa.estimation import SwarmTracker


def _venv(preset="realistic-8", B=3, **kw):
    cfg = load_env_config(preset, **{"shared": "phasor", "info_oracle": False, "max_cycles": 7, **kw})
    return SwarmVectorEnv(cfg, num_envs=B, seed=3)


@pytest.mark.parametrize("extra", [{}, {"obs_delay_steps": 1, "beam_timing": "end"}, {"motion": "drift"}])
def test_filter_features_are_the_kalman_rules_through_auto_resets(extra):
    """max(0, kf_re) is kalman_rule's weight and max(0, kf_re cos psi + kf_im sin psi) kalman_consensus_rule's,
    step for step across episode ends (the vector env resets finished envs; the rules see ``starts``)."""
    env = _venv(observe_filter=True, **extra)
    names = env.core.feature_names()
    i_re, i_im = names.index("kf_re"), names.index("kf_im")
    i_cos, i_sin = names.index("cos_psi"), names.index("sin_psi")
    rules = {n: make_policy(n) for n in ("kalman_rule", "kalman_consensus_rule")}
    for p in rules.values():
        p.reset(env.num_envs)
    obs, state, _ = env.reset(seed=1)
    starts = torch.ones(env.num_envs)
    for t in range(17):  # two episode ends
        w = {n: p.act(obs, state, env.core, starts) for n, p in rules.items()}
        re, im = obs[..., i_re], obs[..., i_im]
        torch.testing.assert_close(re.clamp_min(0.0), w["kalman_rule"], atol=1e-6, rtol=1e-5)
        rotated = re * obs[..., i_cos] + im * obs[..., i_sin]
        torch.testing.assert_close(rotated.clamp_min(0.0), w["kalman_consensus_rule"], atol=1e-5, rtol=1e-4)
        assert float(obs[..., [i_re, i_im]].norm(dim=-1).max()) <= 1.0 + 1e-6  # an expected phasor: |E e^{j d}| <= 1
        obs, state, _, term, trunc, _ = env.step(w["kalman_rule"])
        starts = (term | trunc).float()


def test_filter_features_in_names_sizes_and_state():
    plain, filt = SwarmCore(load_env_config("realistic-8"), 2, seed=0), \
        SwarmCore(load_env_config("realistic-8", observe_filter=True), 2, seed=0)
    for c in (plain, filt):
        c.reset()
    assert "kf_re" not in plain.feature_names()
    assert len(filt.feature_names()) == filt.obs_dim == plain.obs_dim + len(FILTER_FEATURES)
    assert filt.state_dim == plain.state_dim + plain.N * len(FILTER_FEATURES)
    assert filt.observe().shape == (2, filt.N, filt.obs_dim) and filt.state().shape == (2, filt.state_dim)
    # the filter draws no random numbers: the same seed flies the same swarm with or without it
    for _ in range(3):
        w = torch.rand(2, plain.N)
        plain.step(w)
        filt.step(w)
    torch.testing.assert_close(plain.positions, filt.positions, rtol=0, atol=0)
    assert torch.equal(plain.filter_features(), torch.zeros_like(plain.filter_features()))
    assert not torch.equal(filt.filter_features(), torch.zeros_like(filt.filter_features()))


def test_filter_survives_pickling_exactly():
    core = SwarmCore(load_env_config("realistic-8", observe_filter=True), 2, seed=4)
    core.reset()
    for _ in range(3):
        core.step(torch.full((2, core.N), 0.7))
    twin = pickle.loads(pickle.dumps(core))
    for _ in range(3):
        w = torch.rand(2, core.N)
        core.step(w)
        twin.step(w)
    assert torch.equal(core.observe(), twin.observe())


def test_a_core_pickled_before_the_filter_columns_existed_still_steps():
    """A checkpoint written by an earlier version holds a core without the filter's attributes: it resumes."""
    core = SwarmCore(load_env_config("realistic-8"), 2, seed=4)
    core.reset()
    core.step(torch.full((2, core.N), 0.7))
    state = core.__getstate__()
    for k in ("tracker", "_filter_features"):
        del state[k]
    old = SwarmCore.__new__(SwarmCore)
    old.__setstate__(state)
    twin = pickle.loads(pickle.dumps(core))
    for _ in range(3):
        w = torch.rand(2, core.N)
        assert torch.equal(old.step(w)[0], twin.step(w)[0])
    assert torch.equal(old.observe(), twin.observe())


def test_tracker_start_touches_only_the_masked_envs():
    tr = SwarmTracker(1e-3, 0.05, 0.1, 0.0, 0.5)
    g = torch.Generator().manual_seed(0)
    pos, vel = torch.randn(3, 4, 3, generator=g), torch.randn(3, 4, 3, generator=g)
    tr.update(pos, vel, torch.zeros(3, dtype=torch.bool))  # the first call starts every env
    for _ in range(2):
        tr.update(pos + 0.1, vel, torch.zeros(3, dtype=torch.bool))
    before = [t.clone() for t in (tr.x, tr.P, tr.xc, tr.Pc)]
    mask = torch.tensor([False, True, False])
    tr.start(pos, vel, mask)
    for old, new in zip(before, (tr.x, tr.P, tr.xc, tr.Pc)):
        assert torch.equal(old[~mask], new[~mask]) and not torch.equal(old[mask], new[mask])
    with pytest.raises(ValueError, match="q must be"):
        SwarmTracker(-1.0, 0.05, 0.1, 0.0, 0.5)


def test_bad_observe_filter_is_named():
    with pytest.raises(ValueError, match="observe_filter must be true or false"):
        load_env_config("realistic-8", observe_filter="yes")


def test_shared_phase_frame_rotates_the_phase_columns_only():
    """phase_frame: shared reads cos/sin delta_hat_i and kf_re/kf_im rotated by -psi_hat_i (so max(0, kf_re) is then
    kalman_consensus_rule's weight and max(0, cos_delta) consensus_rule's), every other column as in the centre
    frame; phase_rule still acts on the unrotated phase errors."""
    envs = {f: _venv(observe_filter=True, motion="drift", phase_frame=f, consensus_rounds=2) for f in ("centre", "shared")}
    rules = {(n, f): make_policy(n) for n in ("phase_rule", "consensus_rule", "kalman_consensus_rule") for f in envs}
    for p in rules.values():
        p.reset(3)
    obs = {f: e.reset(seed=1)[0] for f, e in envs.items()}
    names = envs["centre"].core.feature_names()
    assert names == envs["shared"].core.feature_names()
    col = {n: names.index(n) for n in ("cos_delta", "sin_delta", "kf_re", "kf_im", "cos_psi", "sin_psi")}
    starts = torch.ones(3)
    for _ in range(4):
        c, s = obs["centre"], obs["shared"]
        cp, sp = c[..., col["cos_psi"]], c[..., col["sin_psi"]]
        for re, im in (("cos_delta", "sin_delta"), ("kf_re", "kf_im")):
            torch.testing.assert_close(s[..., col[re]], c[..., col[re]] * cp + c[..., col[im]] * sp, atol=1e-5, rtol=0)
            torch.testing.assert_close(s[..., col[im]], c[..., col[im]] * cp - c[..., col[re]] * sp, atol=1e-5, rtol=0)
        rest = [i for i in range(c.shape[-1]) if i not in (col["cos_delta"], col["sin_delta"], col["kf_re"], col["kf_im"])]
        assert torch.equal(s[..., rest], c[..., rest])
        assert float((s[..., col["cos_delta"]] - c[..., col["cos_delta"]]).abs().max()) > 1e-2  # it does rotate
        w = {key: p.act(obs[key[1]], None, envs[key[1]].core, starts) for key, p in rules.items()}
        for n in ("phase_rule", "consensus_rule", "kalman_consensus_rule"):
            torch.testing.assert_close(w[n, "shared"], w[n, "centre"], atol=1e-6, rtol=0)
        torch.testing.assert_close(s[..., col["kf_re"]].clamp_min(0.0), w["kalman_consensus_rule", "centre"],
                                   atol=1e-5, rtol=1e-4)
        torch.testing.assert_close(s[..., col["cos_delta"]].clamp_min(0.0), w["consensus_rule", "centre"],
                                   atol=1e-5, rtol=0)
        obs = {f: e.step(w["phase_rule", "centre"])[0] for f, e in envs.items()}
        starts = torch.zeros(3)


def test_shared_phase_frame_needs_the_shared_phasor_and_is_checked_on_load():
    with pytest.raises(ValueError, match="phase_frame: shared .*shared: centroid.*allowed: shared: phasor"):
        load_env_config("realistic-8", phase_frame="shared")
    with pytest.raises(ValueError, match="phase_frame.*centre.*shared"):
        load_env_config("realistic-8", shared="phasor", phase_frame="swarm")
    with pytest.raises(ValueError, match="phase_frame: shared .*observation: paper"):
        load_env_config("realistic-8", shared="phasor", phase_frame="shared", observation="paper")
    with pytest.raises(ValueError, match="phase_frame: both .*observation: paper"):
        load_env_config("realistic-8", shared="phasor", phase_frame="both", observation="paper")


def test_both_phase_frames_append_the_rotated_columns():
    """phase_frame: both: the centre frame's row unchanged, then the shared frame's phase and filter columns."""
    envs = {f: _venv(observe_filter=True, phase_frame=f) for f in ("centre", "shared", "both")}
    obs = {f: e.reset(seed=1)[0] for f, e in envs.items()}
    names = {f: e.core.feature_names() for f, e in envs.items()}
    extra = ("cos_delta_psi", "sin_delta_psi", "kf_re_psi", "kf_im_psi")
    assert names["both"][-len(extra) - 3:-3] == extra and len(names["both"]) == envs["both"].core.obs_dim
    assert envs["both"].state_dim == envs["centre"].state_dim + 8 * len(extra)
    keep = [names["both"].index(n) for n in names["centre"]]
    torch.testing.assert_close(obs["both"][..., keep], obs["centre"], atol=0, rtol=0)
    for n, rotated in zip(extra, ("cos_delta", "sin_delta", "kf_re", "kf_im")):
        torch.testing.assert_close(obs["both"][..., names["both"].index(n)],
                                   obs["shared"][..., names["shared"].index(rotated)], atol=1e-6, rtol=0)

