"""``marl-vaa`` command line: quickstart, demo, bench, train, evaluate, compare (``marl-vaa COMMAND --help``)."""

from __future__ import annotations

import os
import sys
import warnings

COMMANDS = {
    "quickstart": ("marl_vaa.quickstart", "short MAPPO + PPO-LA training and evaluation on paper-8"),
    "demo": ("marl_vaa.demo", "a swarm in the wind with static / phase-rule / oracle weights"),
    "bench": ("marl_vaa.bench.__main__", "simulator env-steps/s benchmark (JSON)"),
    "train": ("marl_vaa.train", "train an algorithm from a YAML config"),
    "evaluate": ("marl_vaa.evaluate", "evaluate a run directory or a named policy"),
    "compare": ("marl_vaa.compare", "train and evaluate an experiment grid, write a report"),
}


def usage() -> str:
    """The top-level help: every command, one line each, and where the options are described."""
    lines = ["usage: marl-vaa COMMAND [options]", "", "UAV-swarm collaborative beamforming under wind: simulators, "
             "training and evaluation.", "", "commands:"]
    lines += [f"  {name:<11} {help_}" for name, (_, help_) in COMMANDS.items()]
    lines += ["", "Run 'marl-vaa COMMAND --help' for a command's options and their defaults.",
              "Start with 'marl-vaa quickstart' (10-20 minutes on 2 cores) or 'marl-vaa demo' (under a minute)."]
    return "\n".join(lines)


def main(argv=None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(usage())
        return
    cmd = argv.pop(0)
    if cmd not in COMMANDS:
        raise SystemExit(f"marl-vaa: unknown command {cmd!r}; allowed: {', '.join(COMMANDS)} "
                         "(marl-vaa --help lists them)")
    import importlib

    try:
        with warnings.catch_warnings():  # a warning reads as one line on the terminal, not a source excerpt
            warnings.showwarning = lambda message, category, *_a, **_k: print(
                f"marl-vaa {cmd}: warning: {message}", file=sys.stderr)
            importlib.import_module(COMMANDS[cmd][0]).main(argv)
    except BrokenPipeError:  # the reader went away (`marl-vaa compare --plan | head`): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at interpreter exit
        raise SystemExit(1) from None


if __name__ == "__main__":
    main()
