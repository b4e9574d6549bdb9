"""What do the steps where a policy switches every UAV off cost it? The policy as it is and with a floor under its weights.

    python train/all_off_steps.py --scenario out/abl8-drift-shear-obsnorm-centroid-prior-diff-pretrain600k-800k/runs/mappo-prior-realistic-8-s0 \
        --policies kalman_rule,phase_rule,prediction:RUN/checkpoints/step-000600000.pt,RUN --floor 1e-5 --episodes 16

D is a ratio of powers (docs/model.md, "Directivity"): it does not change when every weight is scaled by the same
factor, so weights of 1e-5 give the D of their relative amplitudes, while weights of exactly 0 have no beam and the core
floors D at -30 dB. A rule kept literal (phase_rule, kalman_rule: max(0, .)) sets every weight to 0 where every
estimate says the UAV is out of phase, and is scored at -30 dB for that step; a learned Beta policy's mean weights
stay above 0 and are not. For each policy this evaluates, on the held-out episodes of the scenario's run (seed
1000003, ``--episodes``), D, M and the reward as it is and with its weights raised to at least ``--floor``, and the
share of steps at which every weight is 0. ``--policies``: names of fixed policies, run directories, policy or
checkpoint files, or ``prediction:PATH`` for the rule on a predictor learner's prediction (``predictor_rule.py``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from marl_vaa.algos.policies import WrappedPolicy  # noqa: E402
from marl_vaa.evaluate import EVAL_SEED, evaluate_policy, resolve_policy, training_scenario  # noqa: E402
from marl_vaa.physics.beam import OFF_WEIGHT  # noqa: E402
from predictor_rule import PredictionRule  # noqa: E402


class Floored(WrappedPolicy):
    """A policy whose weights [B, N] are raised to at least ``floor``; counts the steps at which every weight of the
    wrapped policy is 0 (``all_off`` of ``steps``)."""

    def __init__(self, policy, floor: float):
        super().__init__(policy)
        self.floor = float(floor)
        self.all_off, self.steps = 0, 0

    @torch.no_grad()
    def act(self, obs: torch.Tensor, state: torch.Tensor, core, starts: torch.Tensor) -> torch.Tensor:
        w = self.policy.act(obs, state, core, starts)
        self.all_off += int((w.amax(-1) <= 0).sum())
        self.steps += w.shape[0]
        return w.clamp_min(self.floor) if self.floor > 0 else w


def _policy(spec: str):
    if spec.startswith("prediction:"):
        return PredictionRule(resolve_policy(spec[len("prediction:"):]))
    return resolve_policy(spec)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenario", required=True, help="a run directory whose training scenario is evaluated")
    p.add_argument("--policies", required=True, help="comma-separated policies (see the module text)")
    p.add_argument("--floor", type=float, default=1e-5, help="the least weight of the floored policy (default: %(default)s)")
    p.add_argument("--episodes", type=int, default=16, help="held-out episodes (default: %(default)s)")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    if a.episodes < 1:
        raise SystemExit(f"{p.prog}: --episodes must be >= 1, got {a.episodes}")
    if not 0.0 < a.floor < OFF_WEIGHT:
        raise SystemExit(f"{p.prog}: --floor must be in (0, {OFF_WEIGHT:g}) (under the weight that counts as off), "
                         f"got {a.floor}")
    try:
        cfg = training_scenario(a.scenario)
    except (FileNotFoundError, ValueError) as e:
        raise SystemExit(f"{p.prog}: {e}") from None
    if cfg is None:
        raise SystemExit(f"{p.prog}: {a.scenario} is not a run directory (allowed: a folder with config.yaml)")
    specs = [s.strip() for s in a.policies.split(",") if s.strip()]
    print(f"$ python train/all_off_steps.py --scenario {a.scenario} --policies {','.join(specs)} --floor {a.floor:g} "
          f"--episodes {a.episodes}")
    print(f"| policy | D (dB) | M (dB) | reward | steps with every weight 0 | D floored at {a.floor:g} (dB) | M floored (dB) "
          "| reward floored |")
    print("|---|---|---|---|---|---|---|---|")
    for spec in specs:
        try:
            base = _policy(spec)
        except (ValueError, FileNotFoundError) as e:
            raise SystemExit(f"{p.prog}: {spec}: {e}") from None
        cells = []
        for floor in (0.0, a.floor):
            pol = Floored(base, floor)  # evaluate_policy resets the policy's state before each run
            s = evaluate_policy(pol, cfg, episodes=a.episodes, seed=EVAL_SEED, refined_episodes=0, keep_steps=False)["summary"]
            cells.append(f"{s['D_dB']:.3f} | {s['M_dB']:.2f} | {s['reward']:.3f}")
            if floor == 0.0:
                cells.append(f"{pol.all_off / max(pol.steps, 1):.4f}")
        print(f"| {spec} | {' | '.join(cells)} |", flush=True)


if __name__ == "__main__":
    main()
