"""The Python snippets of docs/ecosystem.md run as they stand, each where its library is installed
(.ci/run runs this file in the [torchrl], [rllib] and [benchmarl] environments too)."""
import importlib.util
import re
from pathlib import Path

import pytest
import torch

torch.set_num_threads(1)
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")

DOCS = Path(__file__).resolve().parents[1] / "docs" / "ecosystem.md"
NEEDS = (("benchmarl", "benchmarl"), ("marl_vaa.integrations.rllib", "ray.rllib"),
         ("marl_vaa.integrations.torchrl", "torchrl"), ("supersuit", "stable_baselines3"))


def _snippets():
    return re.findall(r"```python\n(.*?)```", DOCS.read_text(), flags=re.S)


def _needs(code: str) -> str:
    for marker, module in NEEDS:
        if marker in code:
            return module
    raise AssertionError("snippet names no library")


def _installed(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def test_every_library_has_a_snippet():
    assert sorted(_needs(c) for c in _snippets()) == sorted(m for _, m in NEEDS)


@pytest.mark.parametrize("index", range(len(_snippets())))
def test_ecosystem_snippet_runs(index):
    code = _snippets()[index]
    module = _needs(code)
    if not _installed(module):
        pytest.skip(f"{module} not installed (its extra lives in its own environment; see docs/ecosystem.md)")
    exec(compile(code, f"{DOCS.name}[snippet {index}]", "exec"), {"__name__": "__docs__"})
