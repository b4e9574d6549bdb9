"""How well each UAV's phasor over the coming hold can be predicted from what it observes: the fit (R^2) of
the raw estimate and of the Kalman filter's expected phasor to the true one.

    python train/phasor_fit.py [--config configs/mappo-realistic-16.yaml] [--shared centroid|phasor]
                               [--frame swarm|estimate] [--envs 32] [--steps 400] [--seed 5] [--set KEY=VALUE]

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
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from marl_vaa.core import HOLD_PHASOR_FRAMES, SwarmCore  # noqa: E402
from marl_vaa.physics.array import rotate_phasor  # noqa: E402
from marl_vaa.train import load_train_config  # noqa: E402

WARMUP = 20  #: steps of each episode left out (the filters start from one estimate)
SHARINGS = ("centroid", "phasor")  #: the sharings whose target can be fitted


def fits(config: str, envs: int, steps: int, seed: int, shared: str = "centroid", frame: str = "swarm",
         sets: tuple = ()) -> dict:
    """{predictor: R^2} and the target's variance, over ``envs`` swarms x ``steps`` steps of ``config``'s env
    with ``shared`` (centroid: the unrotated target and predictors; phasor: all rotated, the target into
    ``frame``, see the module doc); ``sets``: ``KEY=VALUE`` overrides of the config, as ``marl-vaa train --set``
    (for example ``env.motion=drift``)."""
    if shared not in SHARINGS:
        raise ValueError(f"shared must be 'centroid' or 'phasor', got {shared!r}")
    if frame not in HOLD_PHASOR_FRAMES:
        raise ValueError(f"frame must be one of {', '.join(HOLD_PHASOR_FRAMES)}, got {frame!r}")
    cfg = load_train_config(config, list(sets)).env_config().replace(observe_filter=True, shared=shared)
    core = SwarmCore(cfg, envs, seed=seed)
    core.reset()
    core.record_hold_phasor, core.hold_phasor_frame = True, frame
    preds = {"raw": [], "kalman": []}
    targets = []
    for _ in range(steps):
        keep = core.steps >= WARMUP
        d = core.phase_error_estimates()
        raw = torch.stack([torch.cos(d), torch.sin(d)], -1)
        kf = core.filter_features()
        if shared == "phasor":  # rotated by each UAV's shared estimate psi_hat_i
            psi_hat = core.shared_phase()
            raw, kf = rotate_phasor(raw, psi_hat), rotate_phasor(kf, psi_hat)
        core.step(torch.ones(envs, core.N))
        if bool((core.steps >= cfg.max_cycles).any()):
            core.reset(core.steps >= cfg.max_cycles)
        targets.append(core.hold_phasor[keep].double())
        preds["raw"].append(raw[keep].double())
        preds["kalman"].append(kf[keep].double())
    y = torch.cat(targets).reshape(-1, 2)
    sst = float(((y - y.mean(0)) ** 2).sum())
    out = {"rows": y.shape[0], "target_var": sst / y.shape[0]}
    for name, p in preds.items():
        x = torch.cat(p).reshape(-1, 2)
        out[name] = 1.0 - float(((x - y) ** 2).sum()) / sst
        c = float((x * y).sum() / (x * x).sum())  # the least-squares scale
        out[f"{name}, best scale"] = 1.0 - float(((c * x - y) ** 2).sum()) / sst
        out[f"{name} scale"] = c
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
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    try:
        r = fits(a.config, a.envs, a.steps, a.seed, a.shared, a.frame, a.set)
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(f"{p.prog}: {e}") from None
    sets = "".join(f" --set {s}" for s in a.set)
    print(f"{a.config}{sets}, shared {a.shared}, frame {a.frame}: {r['rows']} UAV-steps, "
          f"target variance {r['target_var']:.3f} (Re + Im)")
    print("; ".join(f"R^2 {k} {r[k]:.3f}, best scale ({r[k + ' scale']:.3f}) {r[k + ', best scale']:.3f}"
                    for k in ("raw", "kalman")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
