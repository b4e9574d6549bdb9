"""Is a trained predictor's phasor good enough to act on? Its prediction used as the rules use theirs.

    python train/predictor_rule.py out/abl8-drift-shear-obsnorm-predictor-diff/runs/* --episodes 16

For each run directory of a MAPPO learner trained with ``train.aux_phasor_net: predictor`` (its policy.pt and
config.yaml): evaluate, on the held-out episodes of the ablation tables (seed 1000003, ``--episodes``) of the run's own
scenario, the weight max(0, Re z_hat_i) (clipped to 1) of the predictor's (Re, Im) prediction z_hat_i of each UAV's
phasor over the hold, beside the trained policy itself. With the target in the frame of the UAV's shared estimate
(``aux_phasor_frame: estimate``) this is kalman_consensus_rule's form with the learned filter in place of the Kalman
filters; with ``shared: centroid`` (``aux_phasor_frame: swarm``, unrotated) it is kalman_rule's form.

What it tells: the policy reads the prediction; if the rule built on the prediction beats the policy, the policy does
not use all of it; if the rule built on the prediction is where the policy is, the prediction is what holds it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from marl_vaa.algos.policies import load_policy  # noqa: E402
from marl_vaa.algos.ppo import RecurrentPolicy  # noqa: E402
from marl_vaa.evaluate import EVAL_SEED, evaluate_policy, training_scenario  # noqa: E402


class PredictionRule(RecurrentPolicy):
    """Weights max(0, Re) of a predictor policy's phasor prediction, clipped to 1 (one predictor state per env)."""

    def __init__(self, policy):
        net = policy.net
        if getattr(net, "aux_net", "head") != "predictor":
            raise ValueError("the policy has no separate predictor (trained with aux_phasor_net: head or without "
                             "aux_phasor); allowed: policies trained with train.aux_phasor_net: predictor")
        super().__init__(net)
        self.meta, self.name = getattr(policy, "meta", None), "prediction_rule"

    @torch.no_grad()
    def act(self, obs: torch.Tensor, state: torch.Tensor, core, starts: torch.Tensor) -> torch.Tensor:
        """Weights [B, N] in [0, 1] from local observations [B, N, D]."""
        x, st, B, R = self.step_rows(obs, state, starts)
        _, self.hc, pred = self.net.actor.trunk_and_prediction(x, self.hc, st)
        return pred[0, :, 0].clamp(0.0, 1.0).view(B, R)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", help="run directories (policy.pt and config.yaml) of predictor learners")
    p.add_argument("--episodes", type=int, default=16, help="held-out episodes (default: %(default)s)")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    if a.episodes < 1:
        raise SystemExit(f"{p.prog}: --episodes must be >= 1, got {a.episodes}")
    print(f"$ python train/predictor_rule.py {' '.join(a.runs)} --episodes {a.episodes}")
    print("| run | policy D (dB) | policy M (dB) | policy reward | prediction rule D (dB) | prediction rule M (dB) | "
          "prediction rule reward |")
    print("|---|---|---|---|---|---|---|")
    for run in a.runs:
        d = Path(run)
        if not (d / "policy.pt").is_file():
            raise SystemExit(f"{p.prog}: {d} has no policy.pt (allowed: the run directory of a finished training)")
        try:
            cfg = training_scenario(d)
            policy = load_policy(d / "policy.pt")
            rule = PredictionRule(policy)
        except (ValueError, FileNotFoundError) as e:
            raise SystemExit(f"{p.prog}: {d}: {e}") from None
        out = [evaluate_policy(pol, cfg, episodes=a.episodes, seed=EVAL_SEED, refined_episodes=0,
                               keep_steps=False)["summary"] for pol in (policy, rule)]
        cells = " | ".join(f"{o['D_dB']:.3f} | {o['M_dB']:.2f} | {o['reward']:.3f}" for o in out)
        print(f"| {d.name} | {cells} |", flush=True)


if __name__ == "__main__":
    main()
