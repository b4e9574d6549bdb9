"""The actor and critic networks of recurrent PPO (:mod:`.ppo`), one wiring and its variants each.

Every network maps rows ``x [T, M, in]`` (T steps, M rows) to ``[T, M, out]`` through an encoder, a
memory and a linear head. The memory is an LSTM (the default); with ``recurrent=False`` none (one more
tanh layer of the same width and no state); with ``window=K`` (K >= 2, in place of the LSTM) the last K
input rows of the episode, concatenated and read by the encoder, then the tanh layer: a windowed MLP
whose first layer can learn any linear filter of length K over the inputs (steps before the episode's
start are zeros; its state is the previous K - 1 rows). What a row is depends on the wiring and its options:

- ``mappo``: actor rows are the UAVs' *local* observations (one shared network, R = N rows per env,
  one weight each): decentralised execution.
- ``ppo_la`` with ``actor: flat`` (the paper's PPO-LA): one row per env, the whole global state,
  and a head emitting all N weights (R = 1, action dim N).
- ``ppo_la`` with ``actor: shared``: one row per UAV, that UAV's features from the global state plus
  the swarm-wide ones (wind estimate, D, M, episode time); a :class:`SwarmEncoder` adds a
  permutation-invariant summary of the whole swarm (the mean, or one attention layer, over the UAV
  embeddings) to each row, so the actor sees everything yet learns one per-UAV mapping from N
  samples per step; permuting the UAVs permutes the weights.

Critic: ``centralised`` (one row per env, the global state) or ``local`` (IPPO: one row per UAV,
the actor's own row: the UAV's local observation for mappo, its state row for ``actor: shared``).
``wind_input: zeros`` zeroes the shared wind estimate in the actor's input (an ablation of the wind
information; the critic still sees it). ``obs_norm: true`` standardises every input feature of actor
and critic by its running mean and standard deviation (:class:`InputNorm`; e.g. the velocity estimates,
~0.1 m/s rms, otherwise enter ~5x smaller than the other features). ``aux_phasor: true`` adds a linear
head on the actor's features (its LSTM output) that training fits to each UAV's true phasor over the
coming hold (an auxiliary regression with a privileged target, :mod:`.ppo`); acting never reads it. With
``aux_net: predictor`` the regression has a network of its own instead (:class:`PredictedActor`): a second
memory of the same kind and width over the same input, whose (Re, Im) prediction joins the actor's input; the
policy's gradient stops at the prediction, so the policy's features and the phasor's fit do not compete.
``actor_prior: prediction`` (with the predictor) centres the actor's Beta on the prediction's own weight,
max(0, Re) of the predicted phasor (the form of the rules and of the clairvoyant weight): the head's outputs move
the mean's logit away from it and set the concentration, so an untrained actor acts as that rule;
``prior_concentration`` c >= 1 multiplies that concentration, so the untrained actor's weights spread about
1/sqrt(c) as widely around the rule's (c = 1: the default spread, a Beta std of about 0.11).

Layouts used (:mod:`marl_vaa.core`): a local observation row is ``[per-UAV features (P) | wind
estimate (3) | agent id (N, optional)]``; the global state is ``[N x P per-UAV features | wind
estimate (3) | D_dB/10, M_dB/10, time fraction]``. ``per_uav_dim`` (P) comes from
:func:`per_uav_dim` of the core's feature names.
"""

from __future__ import annotations

import math
from typing import Optional

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..core import WIND_FEATURES

ACTORS = ("flat", "shared")  #: ppo_la actor: one flat network over the state, or one per-UAV head
CRITICS = ("centralised", "local")  #: value over the global state, or over each UAV's own row (IPPO)
POOLS = ("mean", "attention")  #: swarm summary of the shared actor
WIND_INPUTS = ("observed", "zeros")  #: the shared wind estimate in the actor's input, as observed or zeroed
N_WIND = len(WIND_FEATURES)
#: why an auxiliary phasor head needs one actor row per UAV (the config check and the network say the same)
AUX_ROWS_MESSAGE = "aux_phasor needs one actor row per UAV: allowed: mappo, or ppo_la with actor: shared"
#: where the auxiliary phasor regression lives: a linear head on the actor's features, or a separate predictor
#: network whose output the actor reads
AUX_NETS = ("head", "predictor")
#: where the actor's Beta is centred: nowhere (the head alone), or on the predictor's weight max(0, Re z_hat)
ACTOR_PRIORS = ("none", "prediction")
#: where the separate predictor and the prior on it apply (the config check and the network say the same)
PREDICTOR_MESSAGE = ("aux_phasor_net 'predictor' is trained by the auxiliary loss and read by mappo's actor: allowed "
                     "with wiring mappo and aux_phasor > 0")
PRIOR_MESSAGE = ("actor_prior 'prediction' centres the actor on the predictor's weight: allowed with aux_phasor_net: "
                 "predictor")
#: where a concentration factor applies (the config check and the network say the same)
CONCENTRATION_MESSAGE = ("prior_concentration scales the Beta centred on the predictor's weight: allowed other than 1 "
                         "with actor_prior: prediction")

__all__ = ["ACTORS", "ACTOR_PRIORS", "AUX_NETS", "CONCENTRATION_MESSAGE", "PREDICTOR_MESSAGE", "PRIOR_MESSAGE",
           "CRITICS", "POOLS", "WIND_INPUTS", "check_action_margin", "check_prior_concentration", "check_window",
           "InputNorm", "PredictedActor", "RecurrentNet", "SwarmEncoder", "ActorCritic", "beta_dist", "beta_params",
           "beta_log_prob", "beta_log_prob_entropy", "beta_std", "margin_weights", "per_uav_dim"]


def per_uav_dim(feature_names: tuple[str, ...]) -> int:
    """P: the per-UAV features of a local observation row (``core.feature_names()`` without the wind
    estimate and the agent id), which are also each UAV's block of the global state."""
    return sum(1 for f in feature_names if f not in WIND_FEATURES and not f.startswith("id_"))


def check_window(window) -> None:
    """Raise ValueError unless ``window`` (the windowed memory's length, in steps) is 0 or an integer >= 2."""
    if not isinstance(window, int) or isinstance(window, bool) or window < 0 or window == 1:
        raise ValueError(f"window must be 0 (the LSTM, or no memory with recurrent: false) or an integer >= 2 "
                         f"(the last window inputs through an MLP), got {window!r}")


def check_action_margin(margin) -> None:
    """Raise ValueError unless ``margin`` (of :meth:`ActorCritic.to_weights`, in weight units) is in [0, 0.5]."""
    if not (isinstance(margin, (int, float)) and not isinstance(margin, bool) and 0.0 <= margin <= 0.5):
        raise ValueError(f"action_margin must be a number in [0, 0.5] (0: weight = the Beta action), got {margin!r}")


def check_prior_concentration(c) -> None:
    """Raise ValueError unless ``c`` (the factor on the centred Beta's concentration, no unit) is in [1, 1000]."""
    if not (isinstance(c, (int, float)) and not isinstance(c, bool) and 1.0 <= c <= 1000.0):
        raise ValueError(f"prior_concentration must be a number in [1, 1000] (1: the untrained actor's default "
                         f"spread), got {c!r}")


def margin_weights(action: torch.Tensor, margin: float) -> torch.Tensor:
    """Weights in [0, 1] from Beta actions in (0, 1), elementwise: clip((1 + 2 margin) a - margin, 0, 1)
    (the identity for margin 0). A margin > 0 makes weights of exactly 0 and 1 reachable."""
    if not margin:
        return action
    return (action * (1.0 + 2.0 * margin) - margin).clamp(0.0, 1.0)


def _layer(i: int, o: int, std: float = math.sqrt(2)) -> nn.Linear:
    lin = nn.Linear(i, o)
    nn.init.orthogonal_(lin.weight, std)
    nn.init.zeros_(lin.bias)
    return lin


def _mlp_encoder(in_dim: int, hidden: int) -> nn.Sequential:
    return nn.Sequential(_layer(in_dim, hidden), nn.Tanh(), _layer(hidden, hidden), nn.Tanh())


class SwarmEncoder(nn.Module):
    """Per-UAV embedding joined with a permutation-invariant swarm summary: rows [T, B*N, in] -> [T, B*N, hidden].

    ``pool="mean"``: the summary is the mean of the N embeddings; ``"attention"``: one single-head
    self-attention layer over them (no positional encoding, so also permutation-equivariant)."""

    def __init__(self, in_dim: int, hidden: int, n_agents: int, pool: str = "mean"):
        super().__init__()
        self.n_agents, self.pool, self.in_features = n_agents, pool, in_dim
        self.embed = nn.Sequential(_layer(in_dim, hidden), nn.Tanh())
        self.attn = nn.MultiheadAttention(hidden, 1, batch_first=True) if pool == "attention" else None
        self.mix = nn.Sequential(_layer(2 * hidden, hidden), nn.Tanh())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        T, M, _ = x.shape
        e = self.embed(x).reshape(T * (M // self.n_agents), self.n_agents, -1)  # [T*B, N, H]
        if self.attn is None:
            summary = e.mean(1, keepdim=True).expand_as(e)
        else:
            summary, _ = self.attn(e, e, e, need_weights=False)
        return self.mix(torch.cat([e, summary], -1)).reshape(T, M, -1)


class InputNorm(nn.Module):
    """Per-feature running mean and variance of a network's inputs (buffers, saved with the network);
    ``forward`` standardises [..., dim] and clips to +-``clip`` standard deviations. Starts as the identity
    (mean 0, variance 1, count 0); ``update`` merges a batch (Chan et al.'s parallel mean/variance)."""

    def __init__(self, dim: int, clip: float = 10.0, min_var: float = 1e-4):
        super().__init__()
        self.clip, self.min_var = clip, min_var
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.zeros(()))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Merge the rows of x [..., dim] into the running statistics."""
        x = x.reshape(-1, self.mean.numel()).to(self.mean.dtype)
        n = x.shape[0]
        if n == 0:
            return
        m, v = x.mean(0), x.var(0, unbiased=False)
        tot = self.count + n
        d = m - self.mean
        self.var.copy_((self.var * self.count + v * n + d * d * self.count * n / tot) / tot)
        self.mean.add_(d * n / tot)
        self.count.copy_(tot)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return ((x - self.mean) / self.var.clamp_min(self.min_var).sqrt()).clamp(-self.clip, self.clip)


class RecurrentNet(nn.Module):
    """Encoder -> LSTM (or, ``recurrent=False``, a tanh layer of the same width; or, ``window=K``, the
    encoder over the last K input rows, then that tanh layer) -> linear head over [T, M, in] with
    per-step episode-start masks. ``encoder_factory(in_features)`` builds a custom encoder (default: the
    two-layer tanh MLP); with a window its input is the K concatenated rows."""

    def __init__(self, in_dim: int, out_dim: int, hidden: int, head_std: float, recurrent: bool = True,
                 encoder_factory=None, input_norm: bool = False, window: int = 0):
        super().__init__()
        check_window(window)
        self.norm = InputNorm(in_dim) if input_norm else None  #: optional input standardisation
        self.window = window  #: K input rows read at once (0: no window)
        enc_in = in_dim * window if window else in_dim
        self.encoder = encoder_factory(enc_in) if encoder_factory is not None else _mlp_encoder(enc_in, hidden)
        self.in_dim, self.hidden = in_dim, hidden
        self.recurrent = recurrent and not window  #: an LSTM is the memory
        if self.recurrent:
            self.lstm = nn.LSTM(hidden, hidden)
            for name, p in self.lstm.named_parameters():
                if "bias" in name:
                    nn.init.zeros_(p)
                else:
                    nn.init.orthogonal_(p, 1.0)
        else:
            self.mlp = nn.Sequential(_layer(hidden, hidden), nn.Tanh())
        #: width of h and c (0: no state); with a window h holds the previous K - 1 rows (c is unused, zeros)
        self.state_size = hidden if self.recurrent else (window - 1) * in_dim if window else 0
        self.head = _layer(hidden, out_dim, head_std)

    def initial_state(self, m: int, device) -> tuple[torch.Tensor, torch.Tensor]:
        """Zero (h, c), each [1, M, state_size] (empty without a state)."""
        z = torch.zeros(1, m, self.state_size, device=device)
        return z, z.clone()

    def _windows(self, x: torch.Tensor, h: torch.Tensor, starts: torch.Tensor):
        """x [T, M, in] (normalised), h [1, M, (K-1) in], starts [T, M] -> (windows [T, M, K in], new h).

        Row j of step t's window (oldest first) is the input of step t - K + 1 + j, zero where that step
        lies before the latest episode start at or before t (the previous rows come from h)."""
        T, M, D = x.shape
        K = self.window
        full = torch.cat([h[0].view(M, K - 1, D).transpose(0, 1), x], 0)  # [K-1+T, M, D]: step s at index s+K-1
        win = full.unfold(0, K, 1).permute(0, 1, 3, 2)  # [T, M, K, D]: win[t, :, j] = step t-K+1+j
        t = torch.arange(T, device=x.device).view(T, 1)
        last_start = torch.where(starts > 0, t, torch.full_like(t, -K)).cummax(0).values  # [T, M]
        src = t.view(T, 1, 1) - K + 1 + torch.arange(K, device=x.device).view(1, 1, K)  # [T, 1, K]
        win = win * (src >= last_start.unsqueeze(-1)).unsqueeze(-1).to(x.dtype)
        return win.reshape(T, M, K * D), win[-1, :, 1:].reshape(1, M, (K - 1) * D)

    def forward(self, x: torch.Tensor, hc: tuple, starts: torch.Tensor):
        """x [T, M, in], hc ([1, M, S], [1, M, S]), starts [T, M] (1 where an episode starts at t).

        The hidden state is zeroed *before* processing step t when an episode starts at t.
        Returns (out [T, M, out], new hc).
        """
        z, hc = self.trunk(x, hc, starts)
        return self.head(z), hc

    def trunk(self, x: torch.Tensor, hc: tuple, starts: torch.Tensor):
        """:meth:`forward` up to the head: (features [T, M, hidden], new hc)."""
        x = x if self.norm is None else self.norm(x)
        if self.window:
            w, h = self._windows(x, hc[0], starts)
            return self.mlp(self.encoder(w)), (h, hc[1])
        z = self.encoder(x)
        if not self.recurrent:
            return self.mlp(z), hc
        h, c = hc
        T = x.shape[0]
        # one LSTM call per stretch of steps in which no row starts an episode (exactly the per-step
        # recurrence, without T Python-level calls): BPTT chunks usually hold a single stretch
        cuts = [0] + (starts[1:].any(-1).nonzero().flatten() + 1).tolist() + [T] if T > 1 else [0, 1]
        outs = []
        for a, b in zip(cuts[:-1], cuts[1:]):
            keep = (1.0 - starts[a]).view(1, -1, 1)
            y, (h, c) = self.lstm(z[a:b], (h * keep, c * keep))
            outs.append(y)
        return (outs[0] if len(outs) == 1 else torch.cat(outs, 0)), (h, c)


class PredictedActor(nn.Module):
    """An actor reading a predictor's output: rows [T, M, in] -> [T, M, out], the interface of
    :class:`RecurrentNet` that acting and the input statistics use (``in_dim``, ``hidden``, ``state_size``,
    ``initial_state``, ``head``, ``norm``, forward); learning reads :meth:`forward_with_prediction`.

    The predictor is a :class:`RecurrentNet` over the (standardised) input with a linear head of
    ``n_pred`` outputs (trained by a regression of its own, :mod:`.ppo`); the policy is a second one over
    the input joined by the prediction, detached: no policy gradient reaches the predictor. Their states
    are stored side by side, (predictor | policy), in one (h, c) of width ``state_size``."""

    def __init__(self, in_dim: int, out_dim: int, hidden: int, head_std: float, recurrent: bool = True,
                 input_norm: bool = False, window: int = 0, n_pred: int = 2, prior: bool = False,
                 action_margin: float = 0.0, predictor_drop: tuple = (), concentration: float = 1.0):
        super().__init__()
        check_prior_concentration(concentration)
        if any(not 0 <= int(i) < in_dim for i in predictor_drop):
            raise ValueError(f"predictor_drop names input columns: allowed indices 0..{in_dim - 1}, got "
                             f"{list(predictor_drop)}")
        #: the input columns the predictor reads (all but ``predictor_drop``); the policy reads every column
        self.predictor_drop = tuple(sorted({int(i) for i in predictor_drop}))
        keep = [i for i in range(in_dim) if i not in self.predictor_drop]
        self.register_buffer("_keep", torch.tensor(keep, dtype=torch.long), persistent=False)
        if prior and out_dim != 2:
            raise ValueError(f"the prediction prior centres one weight per row: out_dim 2 (a Beta's two "
                             f"parameters), got {out_dim}")
        #: centre the Beta on the action whose weight (after ``action_margin``) is max(0, Re) of the prediction
        self.prior, self.action_margin = prior, float(action_margin)
        self.concentration = float(concentration)  #: factor c on the centred Beta's concentration k
        self.norm = InputNorm(in_dim) if input_norm else None  #: shared by predictor and policy
        self.predictor = RecurrentNet(len(keep), n_pred, hidden, head_std=1.0, recurrent=recurrent, window=window)
        self.policy = RecurrentNet(in_dim + n_pred, out_dim, hidden, head_std, recurrent=recurrent, window=window)
        self.in_dim, self.hidden, self.window = in_dim, hidden, window
        self.recurrent = self.policy.recurrent
        self.head = self.policy.head
        self._split = self.predictor.state_size
        self.state_size = self.predictor.state_size + self.policy.state_size

    def initial_state(self, m: int, device) -> tuple[torch.Tensor, torch.Tensor]:
        """Zero (h, c), each [1, M, state_size]."""
        z = torch.zeros(1, m, self.state_size, device=device)
        return z, z.clone()

    def trunk_and_prediction(self, x: torch.Tensor, hc: tuple, starts: torch.Tensor):
        """x [T, M, in] -> (policy features [T, M, hidden], new hc, prediction [T, M, n_pred])."""
        x = x if self.norm is None else self.norm(x)
        k = self._split
        pred, (hp, cp) = self._predict(x, hc, starts)
        z, (ha, ca) = self.policy.trunk(torch.cat([x, pred.detach()], -1), (hc[0][..., k:], hc[1][..., k:]), starts)
        return z, (torch.cat([hp, ha], -1), torch.cat([cp, ca], -1)), pred

    def predict(self, x: torch.Tensor, hc: tuple, starts: torch.Tensor) -> torch.Tensor:
        """The predictor alone: x [T, M, in] with the (predictor | policy) state hc -> prediction [T, M, n_pred]."""
        return self._predict(x if self.norm is None else self.norm(x), hc, starts)[0]

    def _predict(self, x: torch.Tensor, hc: tuple, starts: torch.Tensor):
        """The predictor over standardised rows x (without the ``predictor_drop`` columns) from its part of hc:
        (prediction, its new (h, c))."""
        x = x.index_select(-1, self._keep) if self.predictor_drop else x
        k = self._split
        return self.predictor(x, (hc[0][..., :k], hc[1][..., :k]), starts)

    def prior_mean(self, pred: torch.Tensor) -> torch.Tensor:
        """[..., n_pred] prediction -> [..., 1] Beta mean m0 in (0, 1) whose weight (margin_weights) is
        min(1, max(0, Re)): m0 = (w + m) / (1 + 2 m) for the action margin m, kept 1e-3 inside (0, 1)."""
        w = pred[..., :1].clamp(0.0, 1.0)
        m = self.action_margin
        return ((w + m) / (1.0 + 2.0 * m)).clamp(1e-3, 1.0 - 1e-3)

    def _centred(self, out: torch.Tensor, pred: torch.Tensor) -> torch.Tensor:
        """The head's (u, v) -> the head output whose :func:`beta_params` are alpha = k mu, beta = k (1 - mu),
        mu = sigmoid(logit(m0) + u) and k = c (1 + softplus(v)) / min(mu, 1 - mu) for the ``concentration`` c (so
        alpha, beta > 1 and the mean is mu: m0 where u = 0)."""
        u, v = out[..., :1], out[..., 1:]
        mu = torch.sigmoid(torch.logit(self.prior_mean(pred.detach())) + u)
        k = self.concentration * (1.0 + F.softplus(v)) / torch.minimum(mu, 1.0 - mu)
        a, b = (k * mu - 1.0).clamp_min(1e-6), (k * (1.0 - mu) - 1.0).clamp_min(1e-6)
        return torch.cat([a + torch.log(-torch.expm1(-a)), b + torch.log(-torch.expm1(-b))], -1)  # softplus^-1

    def forward_with_prediction(self, x: torch.Tensor, hc: tuple, starts: torch.Tensor):
        """x [T, M, in] -> (out [T, M, out] (centred on the prediction with ``prior``), new hc, prediction)."""
        z, hc, pred = self.trunk_and_prediction(x, hc, starts)
        out = self.head(z)
        return (self._centred(out, pred) if self.prior else out), hc, pred

    def forward(self, x: torch.Tensor, hc: tuple, starts: torch.Tensor):
        """As :meth:`RecurrentNet.forward`: (out [T, M, out], new hc)."""
        out, hc, _ = self.forward_with_prediction(x, hc, starts)
        return out, hc


def beta_params(out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(alpha, beta) = 1 + softplus(.) (both > 1: a unimodal Beta) from a head output [..., 2A], each [..., A]."""
    a, b = out.chunk(2, dim=-1)
    return 1.0 + F.softplus(a), 1.0 + F.softplus(b)


def beta_dist(out: torch.Tensor, validate: bool = True) -> torch.distributions.Beta:
    """Beta(alpha, beta) of :func:`beta_params` from a head output [..., 2A].

    ``validate=False`` skips torch.distributions' argument and sample checks (each a host sync and a
    few kernels: the trainer checks its policy once per rollout instead); the numbers are the same."""
    return torch.distributions.Beta(*beta_params(out), validate_args=validate)


def _log_prob_terms(a: torch.Tensor, b: torch.Tensor, x: torch.Tensor):
    ab = a + b
    lnx, ln1x = torch.log(x), torch.log1p(-x)
    lbeta = torch.lgamma(a) + torch.lgamma(b) - torch.lgamma(ab)
    return (a - 1.0) * lnx + (b - 1.0) * ln1x - lbeta, ab, lbeta, lnx, ln1x


def beta_log_prob(alpha: torch.Tensor, beta: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """Elementwise log density (nats) of Beta(alpha, beta) at x in (0, 1): the same numbers as the
    log-probability of :func:`beta_log_prob_entropy` (use that one where a gradient is needed)."""
    return _log_prob_terms(alpha, beta, x)[0]


class _BetaLogProbEntropy(torch.autograd.Function):
    """log p(x) and entropy of Beta(a, b), sharing one set of lgamma / digamma terms, with the
    analytic gradient in (a, b): d log p / da = ln x - psi(a) + psi(a + b); d H / da =
    (a + b - 2) psi'(a + b) - (a - 1) psi'(a) (and likewise in b with ln(1 - x))."""

    @staticmethod
    def forward(ctx, a, b, x):
        logp, ab, lbeta, lnx, ln1x = _log_prob_terms(a, b, x)
        da, db, dab = torch.digamma(a), torch.digamma(b), torch.digamma(ab)
        ent = lbeta - (a - 1.0) * da - (b - 1.0) * db + (ab - 2.0) * dab
        ctx.save_for_backward(a, b, ab, da, db, dab, lnx, ln1x)
        return logp, ent

    @staticmethod
    def backward(ctx, g_logp, g_ent):
        if ctx.needs_input_grad[2]:
            raise RuntimeError("beta_log_prob_entropy: no gradient with respect to the sample x")
        a, b, ab, da, db, dab, lnx, ln1x = ctx.saved_tensors
        common = (ab - 2.0) * torch.polygamma(1, ab)
        ga = g_logp * (lnx - da + dab) + g_ent * (common - (a - 1.0) * torch.polygamma(1, a))
        gb = g_logp * (ln1x - db + dab) + g_ent * (common - (b - 1.0) * torch.polygamma(1, b))
        return ga, gb, None


def beta_log_prob_entropy(alpha: torch.Tensor, beta: torch.Tensor, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(log density at x, entropy), both elementwise and in nats, of Beta(alpha, beta), differentiable in
    alpha and beta (not in x). Equal to torch.distributions.Beta's ``log_prob`` and ``entropy`` to float
    rounding, at about half their forward + backward cost (one set of lgamma / digamma terms for both)."""
    return _BetaLogProbEntropy.apply(alpha, beta, x)


def beta_std(alpha: torch.Tensor, beta: torch.Tensor) -> torch.Tensor:
    """Standard deviation of Beta(alpha, beta), elementwise."""
    ab = alpha + beta
    return (alpha * beta / (ab.pow(2) * (ab + 1))).sqrt()


class ActorCritic(nn.Module):
    """The actor and critic of one wiring and its options (module docstring). Actor rows R, action
    dim A and critic rows C follow from them: ``rows``, ``act_dim``, ``critic_rows``."""

    def __init__(self, wiring: str, n_agents: int, obs_dim: Optional[int], state_dim: int, hidden: int,
                 actor: str = "flat", critic: str = "centralised", recurrent: bool = True, pool: str = "mean",
                 wind_input: str = "observed", per_uav_dim: Optional[int] = None, obs_norm: bool = False,
                 window: int = 0, action_margin: float = 0.0, aux_phasor: bool = False, aux_net: str = "head",
                 actor_prior: str = "none", predictor_drop: tuple = (), prior_concentration: float = 1.0):
        super().__init__()
        check_prior_concentration(prior_concentration)
        if prior_concentration != 1.0 and actor_prior != "prediction":
            raise ValueError(f"{CONCENTRATION_MESSAGE}, got actor_prior {actor_prior}")
        if actor_prior not in ACTOR_PRIORS:
            raise ValueError(f"unknown actor_prior {actor_prior!r}; allowed: {', '.join(ACTOR_PRIORS)}")
        if actor_prior == "prediction" and aux_net != "predictor":
            raise ValueError(f"{PRIOR_MESSAGE}, got aux_phasor_net {aux_net}")
        if aux_net not in AUX_NETS:
            raise ValueError(f"unknown aux_net {aux_net!r}; allowed: {', '.join(AUX_NETS)}")
        if aux_net == "predictor" and not aux_phasor:
            raise ValueError(f"{PREDICTOR_MESSAGE}, got no auxiliary phasor loss")
        self.wiring, self.n_agents, self.obs_dim, self.state_dim = wiring, n_agents, obs_dim, state_dim
        check_action_margin(action_margin)
        self.obs_norm, self.action_margin = obs_norm, float(action_margin)
        self.actor_kind, self.critic_kind, self.pool, self.wind_input = actor, critic, pool, wind_input
        self.per_uav_dim = per_uav_dim
        rows_needed = actor == "shared" or critic == "local" or wind_input != "observed"
        if rows_needed and per_uav_dim is None:
            raise ValueError("per_uav_dim is needed for actor: shared, critic: local or wind_input: zeros")
        self.shared = wiring == "ppo_la" and actor == "shared"
        P = per_uav_dim or 0
        self.global_dim = state_dim - n_agents * P  # wind estimate + D, M, time
        row_dim = P + self.global_dim  # one UAV's state row for the shared actor / its local critic
        if wiring == "mappo":
            self.rows, self.act_dim, actor_in = n_agents, 1, obs_dim
        elif self.shared:
            self.rows, self.act_dim, actor_in = n_agents, 1, row_dim
        else:
            self.rows, self.act_dim, actor_in = 1, n_agents, state_dim
        enc = (lambda i: SwarmEncoder(i, hidden, n_agents, pool)) if self.shared else None
        self.aux_net, self.actor_prior = aux_net, actor_prior
        if aux_net == "predictor":
            if self.shared:
                raise ValueError(f"{PREDICTOR_MESSAGE}, got ppo_la with actor: shared (use aux_phasor_net: head)")
            self.actor = PredictedActor(actor_in, 2 * self.act_dim, hidden, head_std=0.01, recurrent=recurrent,
                                        input_norm=obs_norm, window=window, prior=actor_prior == "prediction",
                                        action_margin=action_margin, predictor_drop=predictor_drop,
                                        concentration=prior_concentration)
        elif predictor_drop:
            raise ValueError(f"predictor_drop leaves columns out of a separate predictor's input: allowed only with "
                             f"aux_net: predictor, got aux_net {aux_net}")
        else:
            self.actor = RecurrentNet(actor_in, 2 * self.act_dim, hidden, head_std=0.01, recurrent=recurrent,
                                      encoder_factory=enc, input_norm=obs_norm, window=window)
        if critic == "local":
            self.critic_rows, critic_in = n_agents, (obs_dim if wiring == "mappo" else row_dim)
        else:
            self.critic_rows, critic_in = 1, state_dim
        self.critic = RecurrentNet(critic_in, 1, hidden, head_std=1.0, recurrent=recurrent, input_norm=obs_norm,
                                   window=window)
        if aux_phasor and self.rows != n_agents:
            raise ValueError(AUX_ROWS_MESSAGE)
        #: training only: a linear head on the actor's features predicting (Re, Im) of the UAV's true phasor over
        #: the coming hold (an auxiliary target; acting never uses it); with aux_net: predictor the actor's own
        #: predictor does that instead
        self.aux_head = _layer(hidden, 2, 1.0) if aux_phasor and aux_net == "head" else None
        self.has_aux = bool(aux_phasor)  #: a phasor prediction is trained (head or predictor)

    def ctor_args(self) -> dict:
        """The constructor arguments (what a policy file stores to rebuild this network)."""
        return {"wiring": self.wiring, "n_agents": self.n_agents, "obs_dim": self.obs_dim, "state_dim": self.state_dim,
                "hidden": self.actor.hidden, "actor": self.actor_kind, "critic": self.critic_kind,
                "recurrent": self.actor.recurrent, "pool": self.pool, "wind_input": self.wind_input,
                "per_uav_dim": self.per_uav_dim, "obs_norm": self.obs_norm, "window": self.actor.window,
                "action_margin": self.action_margin, "aux_phasor": self.has_aux, "aux_net": self.aux_net,
                "actor_prior": self.actor_prior,
                **({"predictor_drop": list(self.actor.predictor_drop)}
                   if self.aux_net == "predictor" and self.actor.predictor_drop else {}),
                **({"prior_concentration": self.actor.concentration}
                   if self.aux_net == "predictor" and self.actor.concentration != 1.0 else {})}

    def actor_forward(self, x: torch.Tensor, hc: tuple, starts: torch.Tensor):
        """The actor over rows x [T, M, in]: (head output [T, M, 2A], new hc, the phasor prediction [T, M, 2]
        of the auxiliary head or predictor, or None without ``aux_phasor``)."""
        if self.aux_net == "predictor":
            return self.actor.forward_with_prediction(x, hc, starts)
        feats, hc = self.actor.trunk(x, hc, starts)
        return self.actor.head(feats), hc, (self.aux_head(feats) if self.aux_head is not None else None)

    def grad_groups(self) -> list[list[nn.Parameter]]:
        """The parameter groups whose gradients are clipped separately: all of them together, or with a
        predictor, the predictor's apart from the rest (its regression does not shrink the policy's step)."""
        if self.aux_net != "predictor":
            return [list(self.parameters())]
        pred = {id(p) for p in self.actor.predictor.parameters()}
        return [[p for p in self.parameters() if id(p) not in pred], list(self.actor.predictor.parameters())]

    def update_input_norms(self, actor_in: torch.Tensor, critic_in: torch.Tensor) -> None:
        """With ``obs_norm``: merge a rollout's actor and critic inputs into their running statistics."""
        if self.obs_norm:
            self.actor.norm.update(actor_in)
            self.critic.norm.update(critic_in)

    def state_rows(self, state: torch.Tensor) -> torch.Tensor:
        """[B, S] global state -> [B, N, P + global] rows: each UAV's block joined with the swarm-wide features."""
        B, N, P = state.shape[0], self.n_agents, self.per_uav_dim
        per = state[:, : N * P].reshape(B, N, P)
        glob = state[:, N * P:].unsqueeze(1).expand(B, N, self.global_dim)
        return torch.cat([per, glob], -1)

    def _masked(self, obs: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.wind_input == "observed":
            return obs, state
        P, NP = self.per_uav_dim, self.n_agents * self.per_uav_dim
        obs, state = obs.clone(), state.clone()
        obs[..., P: P + N_WIND] = 0.0
        state[..., NP: NP + N_WIND] = 0.0
        return obs, state

    def actor_input(self, obs: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """[B, R, in]: local observations per UAV (mappo), the global state (flat ppo_la) or per-UAV
        state rows (shared ppo_la); with ``wind_input: zeros`` the wind estimate is zeroed."""
        obs, state = self._masked(obs, state)
        if self.wiring == "mappo":
            return obs
        return self.state_rows(state) if self.shared else state.unsqueeze(1)

    def critic_input(self, obs: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """[B, C, in]: the global state (centralised) or each UAV's own row (local)."""
        if self.critic_kind == "centralised":
            return state.unsqueeze(1)
        return obs if self.wiring == "mappo" else self.state_rows(state)

    def to_weights(self, action: torch.Tensor) -> torch.Tensor:
        """[B, R, A] Beta actions in (0, 1) -> [B, N] weights in [0, 1]. With ``action_margin`` m > 0 the
        action is stretched to (-m, 1 + m) and clipped, w = clip((1 + 2m) a - m, 0, 1), so that a weight of
        exactly 0 or 1 (which max(0, cos) gives about half of the UAVs) is reached with a finite Beta."""
        return margin_weights(action.reshape(action.shape[0], self.n_agents), self.action_margin)
