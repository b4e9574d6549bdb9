"""Thin adapters to other RL libraries, each behind an optional extra (``pip install marl-vaa[torchrl]``,
``[rllib]``, ``[benchmarl]``): ``integrations.torchrl``, ``integrations.rllib``, ``integrations.benchmarl``.
Import the submodule you need; nothing here imports those libraries. See docs/ecosystem.md."""
