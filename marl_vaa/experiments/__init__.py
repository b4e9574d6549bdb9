"""Experiments: a grid of training runs and evaluation cells, resumable, with statistics over seeds.

Layout of an experiment's output folder ``out``: ``experiment.yaml`` (the validated config),
``runs/<label>/`` (one training run each, :mod:`.runs`; ``runs/<label>.lock`` while a worker trains it), ``cells/<policy>/<scenario>-<hash>.json``
(one evaluated cell each, :mod:`.cells`), ``figures/`` and ``report.md`` (written by
:mod:`marl_vaa.report.comparison`).

Modules, one job each: :mod:`.spec` (the YAML schema and its validation), :mod:`.plan` (which cells
each table needs), :mod:`.runs` (training-run reuse), :mod:`.cells` (the cell cache), :mod:`.runner`
(train and evaluate with a trainer and an evaluation function passed in), :mod:`.stats` (mean and
CI over seeds), :mod:`.tables` (tables read from the cache), :mod:`.traces` (episode traces for the
figures), :mod:`.paper_values` (the paper's initial values on our swarms), :mod:`.store` (the files a later
sitting needs to resume) and :mod:`.training_study` (the study of docs/training.md: one scenario per preset, several seeds).
"""

from .cells import CellCache, MissingCell
from .plan import plan_text
from .runner import Runner
from .runs import run_finished, run_meta
from .spec import Experiment, RunSpec, Scenario, load_experiment
from .stats import METRICS, MetricEstimate, aggregate

__all__ = ["CellCache", "MissingCell", "plan_text", "Runner", "run_finished", "run_meta", "Experiment", "RunSpec",
           "Scenario", "load_experiment", "METRICS", "MetricEstimate", "aggregate"]
