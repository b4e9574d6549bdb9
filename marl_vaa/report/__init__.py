"""Figures and markdown writers: every PNG and report page the project writes.

- :mod:`marl_vaa.report.plots`: matplotlib helpers on plain arrays (the one training-curve plot,
  the beam image, the swarm frame of ``env.render()``).
- :mod:`marl_vaa.report.text`: the one ``mean ± CI`` formatter, the provenance header, table notes.
- :mod:`marl_vaa.report.figures`: the comparison's figures.
- :mod:`marl_vaa.report.sweeps`: the generalisation sweeps' figures (D against consensus rounds, D
  against noise and delay).
- :mod:`marl_vaa.report.comparison`: the comparison's ``report.md``.
- :mod:`marl_vaa.report.training`: the training study's page (docs/training.md).
- :mod:`marl_vaa.report.publish`: copy a finished comparison into docs/results.md.

This package imports no module above it; nothing is imported here, so ``marl_vaa.report.plots``
loads without matplotlib until a figure is drawn.
"""
