"""How well each UAV's phasor over the coming hold can be predicted from what it observes: the fit (R^2) of
the raw estimate and of the Kalman filter's expected phasor to the true one.

    python train/phasor_fit.py [--config configs/mappo-realistic-16.yaml] [--shared centroid|phasor]
                               [--frame swarm|estimate] [--envs 32] [--steps 400] [--seed 5] [--set KEY=VALUE]
                               [--learn [--hidden 64] [--chunk 10] [--epochs 10,50,100] [--minibatches 4]]

The target is what ``train.aux_phasor`` regresses: z_i = sum_k a_k exp(j delta_ik), UAV i's true phasor
over the points where the step scores the beam (``SwarmCore.hold_phasor``; max(0, Re z_i) is
clairvoyant_local's weight). Predictors, each (Re, Im) per UAV at the decision instant:
``raw``: exp(j delta_hat_i) of its current position estimate (the phase rule's input, max(0, cos delta_hat_i));
``kalman``: the expected phasor over the hold from the constant-velocity Kalman filters of its own estimates
(``env.observe_filter``'s columns, kalman_rule's input, max(0, Re)). With ``--shared phasor`` the target is the
one ``aux_phasor`` regresses with that sharing, z_i exp(-j psi), psi = arg sum_i z_i (the swarm's true phase over
the hold; max(0, Re) is clairvoyant_consensus's weight), and every predictor is rotated by the UAV's shared
estimate psi_hat_i (the consensus value of the phase of the swarm's mean estimated phasor): ``raw`` is then
consensus_rule's input and ``kalman`` kalman_consensus_rule's; ``--frame estimate`` rotates the target by psi_hat_i
as well (``train.aux_phasor_frame: estimate``). Each predictor also times the one scalar that fits
it best (``best scale``: the hold and the noise shrink the phasor). R^2 = 1 - (summed squared error) /
(summed variance of the targets' two components), the definition of ``aux_r2`` in progress.csv. The
training config's environment (with ``shared`` set as asked), weights all 1 (they do not move the UAVs), steps
after each env's first 20 (the filters' start-up) only. Seeded: same arguments, same numbers.

``--learn``: what the actor's own network can learn of the target with the target given. The actor's network
(:class:`~marl_vaa.algos.networks.RecurrentNet`: the two-layer tanh encoder, an LSTM of ``--hidden``, a linear
head; inputs standardised as ``obs_norm: true``) is trained by regression alone (squared error of (Re, Im),
Adam, truncated BPTT over ``--chunk`` steps, the state carried between chunks) on the UAVs' observation rows
of ``--envs`` swarms (the actor's input, without the filter's columns), and scored on as many other swarms
(another seed) after each of ``--epochs``: the fit an auxiliary head could reach if nothing else shaped the
features, against the filter's.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from marl_vaa.algos.networks import RecurrentNet, check_window  # noqa: E402
from marl_vaa.core import FILTER_FEATURES, HOLD_PHASOR_FRAMES, ROTATED_FILTER_FEATURES, SwarmCore  # noqa: E402
from marl_vaa.physics.array import rotate_phasor  # noqa: E402
from marl_vaa.train import load_train_config  # noqa: E402

WARMUP = 20  #: steps of each episode left out (the filters start from one estimate)
SHARINGS = ("centroid", "phasor")  #: the sharings whose target can be fitted


def rollout(config: str, envs: int, steps: int, seed: int, shared: str = "centroid", frame: str = "swarm",
            sets: tuple = ()) -> dict:
    """``steps`` steps of ``envs`` swarms of ``config``'s env (weights all 1; episodes restart at max_cycles):
    per step, the target, the raw and Kalman predictors (each [T, B, N, 2]), the UAVs' observation rows without
    the filter's columns (``obs`` [T, B, N, F], the actor's input), ``starts`` [T, B] (an episode's first step)
    and ``keep`` [T, B] (after the filters' start-up). Arguments as :func:`fits`."""
    if shared not in SHARINGS:
        raise ValueError(f"shared must be 'centroid' or 'phasor', got {shared!r}")
    if frame not in HOLD_PHASOR_FRAMES:
        raise ValueError(f"frame must be one of {', '.join(HOLD_PHASOR_FRAMES)}, got {frame!r}")
    if steps <= WARMUP:
        raise ValueError(f"steps must exceed the {WARMUP} start-up steps left out, got {steps}")
    cfg = load_train_config(config, list(sets)).env_config().replace(observe_filter=True, shared=shared)
    core = SwarmCore(cfg, envs, seed=seed)
    core.reset()
    core.record_hold_phasor, core.hold_phasor_frame = True, frame
    cols = [i for i, n in enumerate(core.feature_names()) if n not in FILTER_FEATURES + ROTATED_FILTER_FEATURES]
    cols += list(range(len(core.feature_names()), core.obs_dim))  # the wind estimate and any agent id
    out = {k: [] for k in ("target", "raw", "kalman", "obs", "starts", "keep")}
    for _ in range(steps):
        out["keep"].append(core.steps >= WARMUP)
        out["starts"].append(core.steps == 0)
        out["obs"].append(core.observe()[..., cols])
        d = core.phase_error_estimates()
        raw = torch.stack([torch.cos(d), torch.sin(d)], -1)
        kf = core.filter_features()
        if shared == "phasor":  # rotated by each UAV's shared estimate psi_hat_i
            psi_hat = core.shared_phase()
            raw, kf = rotate_phasor(raw, psi_hat), rotate_phasor(kf, psi_hat)
        core.step(torch.ones(envs, core.N))
        if bool((core.steps >= cfg.max_cycles).any()):
            core.reset(core.steps >= cfg.max_cycles)
        out["target"].append(core.hold_phasor.clone())
        out["raw"].append(raw)
        out["kalman"].append(kf)
    return {k: torch.stack(v) for k, v in out.items()}


def fits(config: str, envs: int, steps: int, seed: int, shared: str = "centroid", frame: str = "swarm",
         sets: tuple = ()) -> dict:
    """{predictor: R^2} and the target's variance, over ``envs`` swarms x ``steps`` steps of ``config``'s env
    with ``shared`` (centroid: the unrotated target and predictors; phasor: all rotated, the target into
    ``frame``, see the module doc); ``sets``: ``KEY=VALUE`` overrides of the config, as ``marl-vaa train --set``
    (for example ``env.motion=drift``)."""
    return fits_of(rollout(config, envs, steps, seed, shared, frame, sets))


def fits_of(d: dict) -> dict:
    """:func:`fits` of one :func:`rollout`'s output ``d``."""
    keep = d["keep"]
    y = d["target"][keep].double().reshape(-1, 2)
    sst = float(((y - y.mean(0)) ** 2).sum())
    out = {"rows": y.shape[0], "target_var": sst / y.shape[0]}
    for name in ("raw", "kalman"):
        x = d[name][keep].double().reshape(-1, 2)
        out[name] = 1.0 - float(((x - y) ** 2).sum()) / sst
        c = float((x * y).sum() / (x * x).sum())  # the least-squares scale
        out[f"{name}, best scale"] = 1.0 - float(((c * x - y) ** 2).sum()) / sst
        out[f"{name} scale"] = c
    return out


def learned_fit(config: str, envs: int, steps: int, seed: int, shared: str = "centroid", frame: str = "swarm",
                sets: tuple = (), hidden: int = 64, chunk: int = 10, epochs: tuple = (10, 50, 100), lr: float = 1e-3,
                minibatches: int = 4, window: int = 0, train: dict = None) -> dict:
    """The held-out R^2 of the actor's network trained by regression on the target (module doc, ``--learn``):
    {epoch: R^2} after each of ``epochs``, and ``"kalman"``: the filter's R^2 on the same held-out swarms.
    Trained on ``envs`` swarms of ``seed``, scored on ``envs`` swarms of ``seed + 1``; ``minibatches`` splits
    the rows (UAVs) per chunk; ``window`` K >= 2: the windowed MLP over the last K rows in place of the LSTM
    (``train.window``); ``train``: the training swarms' :func:`rollout` if the caller has it (not rolled out
    again); other arguments as :func:`fits`."""
    torch.manual_seed(seed)
    train = train if train is not None else rollout(config, envs, steps, seed, shared, frame, sets)
    test = rollout(config, envs, steps, seed + 1, shared, frame, sets)
    F = train["obs"].shape[-1]
    net = RecurrentNet(F, 2, hidden, head_std=1.0, input_norm=True, window=window)
    net.norm.update(train["obs"][train["keep"]].float())
    opt = torch.optim.Adam(net.parameters(), lr=lr)

    def rows(d):  # [T, B, N, ...] -> [T, B*N, ...]; per-env masks repeated per UAV
        T, B, N = d["obs"].shape[:3]
        rep = lambda m: m.unsqueeze(-1).expand(T, B, N).reshape(T, B * N)  # noqa: E731
        return (d["obs"].reshape(T, B * N, F).float(), d["target"].reshape(T, B * N, 2).float(),
                rep(d["starts"]).float(), rep(d["keep"]))

    x, y, st, kp = rows(train)
    xt, yt, stt, kpt = rows(test)
    y_keep = yt[kpt].double()
    sst = float(((y_keep - y_keep.mean(0)) ** 2).sum())
    out = {"kalman": fits_of(test)["kalman"]}
    T, M = x.shape[:2]
    for ep in range(1, max(epochs) + 1):
        for part in torch.randperm(M).chunk(minibatches):
            hc = net.initial_state(len(part), x.device)
            for a in range(0, T, chunk):
                b = min(a + chunk, T)
                pred, hc = net(x[a:b, part], hc, st[a:b, part])
                hc = (hc[0].detach(), hc[1].detach())
                m = kp[a:b, part]
                if bool(m.any()):
                    loss = (pred[m] - y[a:b, part][m]).pow(2).sum(-1).mean()
                    opt.zero_grad()
                    loss.backward()
                    opt.step()
        if ep in epochs:
            with torch.no_grad():
                pred, _ = net(xt, net.initial_state(xt.shape[1], xt.device), stt)
            out[ep] = 1.0 - float(((pred[kpt].double() - y_keep) ** 2).sum()) / sst
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python train/phasor_fit.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default="configs/mappo-realistic-16.yaml", help="training config whose env is used")
    p.add_argument("--shared", default="centroid", choices=SHARINGS,
                   help="the sharing whose target is fitted (phasor: rotated by the swarm's phase)")
    p.add_argument("--frame", default="swarm", choices=HOLD_PHASOR_FRAMES,
                   help="with --shared phasor: rotate the target by the swarm's true phase or by psi_hat_i")
    p.add_argument("--envs", type=int, default=32, help="swarms stepped at once")
    p.add_argument("--steps", type=int, default=400, help="steps of every swarm (episodes restart at max_cycles)")
    p.add_argument("--seed", type=int, default=5)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key, dotted keys, YAML values, repeatable, e.g. --set env.motion=drift")
    p.add_argument("--learn", action="store_true",
                   help="also train the actor's network by regression on the target and report its held-out fit")
    p.add_argument("--hidden", type=int, default=64, help="with --learn: the network's width")
    p.add_argument("--chunk", type=int, default=10, help="with --learn: BPTT steps per update")
    p.add_argument("--epochs", default="10,50,100", help="with --learn: the epochs after which the fit is reported")
    p.add_argument("--minibatches", type=int, default=4,
                   help="with --learn: minibatches of UAV rows per epoch (gradient steps per chunk and epoch)")
    p.add_argument("--window", type=int, default=0,
                   help="with --learn: K >= 2 reads the last K rows with an MLP in place of the LSTM (train.window)")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    try:
        epochs = tuple(sorted({int(e) for e in a.epochs.split(",")}))
        if min(epochs) < 1:
            raise ValueError
    except ValueError:
        raise SystemExit(f"{p.prog}: --epochs must be comma-separated positive integers, got {a.epochs!r}") from None
    for k in ("hidden", "chunk", "envs", "minibatches"):
        if getattr(a, k) < 1:
            raise SystemExit(f"{p.prog}: --{k} must be an integer >= 1, got {getattr(a, k)}")
    try:
        check_window(a.window)
        d = rollout(a.config, a.envs, a.steps, a.seed, a.shared, a.frame, a.set)
        r = fits_of(d)
        learned = (learned_fit(a.config, a.envs, a.steps, a.seed, a.shared, a.frame, a.set, a.hidden, a.chunk, epochs,
                               minibatches=a.minibatches, window=a.window, train=d)
                   if a.learn else None)
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(f"{p.prog}: {e}") from None
    sets = "".join(f" --set {s}" for s in a.set)
    print(f"{a.config}{sets}, shared {a.shared}, frame {a.frame}: {r['rows']} UAV-steps, "
          f"target variance {r['target_var']:.3f} (Re + Im)")
    print("; ".join(f"R^2 {k} {r[k]:.3f}, best scale ({r[k + ' scale']:.3f}) {r[k + ', best scale']:.3f}"
                    for k in ("raw", "kalman")))
    if learned is not None:
        memory = f"window {a.window}" if a.window else f"LSTM, BPTT {a.chunk}"
        memory += f", {a.minibatches} minibatches" if a.minibatches != 4 else ""
        print(f"learned (width {a.hidden}, {memory}, held-out swarms of seed {a.seed + 1}): "
              + "; ".join(f"epoch {e}: R^2 {learned[e]:.3f}" for e in epochs)
              + f"; the filter on the same swarms: R^2 {learned['kalman']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
