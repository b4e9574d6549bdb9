"""A recurrent actor's held-out D at its Beta mean (what evaluation scores) and with its weights sampled (what training sees).

    R=out/abl8-drift-shear-obsnorm-centroid-prior-diff-pretrain600k-800k/runs/mappo-prior-realistic-8
    python train/sampled_policy.py $R-s0/checkpoints/step-000600000.pt $R-s0 --episodes 16
    python train/sampled_policy.py $R-s0/checkpoints/step-000600000.pt --episodes 16 --concentration 4,16,64

PPO improves the policy it samples from: where the sampled weights spread widely around the mean, the first updates
can raise the training D by narrowing the spread while the mean, which the held-out evaluation scores, moves
elsewhere. For each policy (a run directory, a policy file or a training checkpoint of a recurrent run) this evaluates
both on the same held-out episodes of the policy's own training scenario (seed 1000003, ``--episodes``; the samples
drawn from torch's generator seeded with ``--seed`` before each evaluation), with the mean std of the sampled Beta (in action units, as the trainer's ``action_std``).
``--concentration c,...`` (an actor centred on its predictor, ``actor_prior: prediction``) also scores the samples
with the centred Beta's concentration multiplied by each c (``train.prior_concentration``; the mean is unchanged).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from marl_vaa.algos.networks import check_prior_concentration  # noqa: E402
from marl_vaa.algos.policies import WrappedPolicy  # noqa: E402
from marl_vaa.algos.ppo import RecurrentPolicy  # noqa: E402
from marl_vaa.config import EnvConfig  # noqa: E402
from marl_vaa.evaluate import EVAL_SEED, evaluate_policy, resolve_policy  # noqa: E402


def load(spec: str, deterministic: bool) -> RecurrentPolicy:
    """The recurrent policy of a run directory, policy file or training checkpoint, acting at its Beta mean
    (``deterministic``) or sampling; ValueError / FileNotFoundError (one line) for anything else."""
    if not Path(spec).exists():
        raise FileNotFoundError("no such file or folder (allowed: a recurrent run's directory, policy file or "
                                "training checkpoint)")
    pol = resolve_policy(spec, deterministic=deterministic)
    if not isinstance(pol, RecurrentPolicy):
        raise ValueError(f"a {type(pol).__name__}; allowed: a recurrent run's policy (mappo, ppo_la)")
    return pol


class StdMeter(WrappedPolicy):
    """Wraps a sampling policy: records the mean std of its Beta over the steps (in action units, before the action
    margin's stretch of (1 + 2m))."""

    def __init__(self, policy: RecurrentPolicy):
        super().__init__(policy)
        self.std_sum, self.n = 0.0, 0

    def act(self, obs, state, core, starts):
        w = self.policy.act(obs, state, core, starts)
        self.std_sum, self.n = self.std_sum + float(self.policy.last_dist.stddev.mean()), self.n + 1
        return w


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("policies", nargs="+", help="run directories, policy files or training checkpoints")
    p.add_argument("--episodes", type=int, default=16, help="held-out episodes (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the samples (default: %(default)s)")
    p.add_argument("--concentration", default="", help="comma-separated factors c >= 1 on the centred Beta's "
                                                        "concentration to score the samples with (default: none)")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    if a.episodes < 1:
        raise SystemExit(f"{p.prog}: --episodes must be >= 1, got {a.episodes}")
    try:
        factors = [float(c) for c in a.concentration.split(",") if c.strip()]
        for c in factors:
            check_prior_concentration(c)
    except ValueError as e:
        raise SystemExit(f"{p.prog}: --concentration: {e}") from None
    print(f"$ python train/sampled_policy.py {' '.join(a.policies)} --episodes {a.episodes} --seed {a.seed}"
          + (f" --concentration {a.concentration}" if factors else ""))
    print("| policy | concentration factor | D at the mean (dB) | M (dB) | reward | D sampled (dB) | M (dB) | reward "
          "| Beta std of the samples (action units) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for spec in a.policies:
        try:
            mean_pol = load(spec, deterministic=True)
            if factors and not getattr(mean_pol.net.actor, "prior", False):
                raise ValueError("--concentration applies to an actor centred on its predictor (actor_prior: "
                                 "prediction)")
        except (ValueError, FileNotFoundError) as e:
            raise SystemExit(f"{p.prog}: {spec}: {e}") from None
        scenario = EnvConfig.from_dict(mean_pol.meta["env"])

        def score(pol):
            return evaluate_policy(pol, scenario, episodes=a.episodes, seed=EVAL_SEED, refined_episodes=0,
                                   keep_steps=False)["summary"]

        m = score(mean_pol)
        own = getattr(mean_pol.net.actor, "concentration", 1.0)
        for c in [own] + [c for c in factors if c != own]:
            sampler = load(spec, deterministic=False)
            if getattr(sampler.net.actor, "prior", False):
                sampler.net.actor.concentration = c
            meter = StdMeter(sampler)
            torch.manual_seed(a.seed)
            s = score(meter)
            print(f"| {spec} | {c:g} | {m['D_dB']:.3f} | {m['M_dB']:.2f} | {m['reward']:.3f} | {s['D_dB']:.3f} | "
                  f"{s['M_dB']:.2f} | {s['reward']:.3f} | {meter.std_sum / max(meter.n, 1):.4f} |", flush=True)


if __name__ == "__main__":
    main()
