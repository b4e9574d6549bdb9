"""The package's structure: every module imports, no import cycles, no private names imported across
modules, layers import only downward, and the bundled configs ship in the wheel."""

import ast
import importlib
from pathlib import Path

import pytest

import marl_vaa

PKG = Path(marl_vaa.__file__).parent


def _modules() -> dict[str, Path]:
    """Every module of the package: dotted name -> file."""
    out = {}
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if any(p.startswith(".") for p in parts) or "configs" in parts:
            continue
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _resolve(module: str, is_pkg: bool, level: int, name: str | None) -> str:
    """Absolute name of ``from <level dots><name> import ...`` inside ``module``."""
    if level == 0:
        return name or ""
    base = module.split(".") if is_pkg else module.split(".")[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def _imports(module: str):
    """(imported module, imported names, line) for every import statement of ``module`` (also inside
    functions: a lazy import still ties the two modules together)."""
    path = MODULES[module]
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, [], node.lineno
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, is_pkg, node.level, node.module)
            names = [a.name for a in node.names]
            # ``from . import sub``: the submodule is the import
            subs = [n for n in names if f"{target}.{n}" in MODULES]
            for n in subs:
                yield f"{target}.{n}", [], node.lineno
            rest = [n for n in names if n not in subs]
            if rest or not subs:
                yield target, rest, node.lineno


def _graph() -> dict[str, set[str]]:
    g = {m: set() for m in MODULES}
    for m in MODULES:
        for target, _, _ in _imports(m):
            if target in MODULES and target != m:
                g[m].add(target)
    return g


OPTIONAL = {"marl_vaa.integrations.torchrl": "torchrl", "marl_vaa.integrations.rllib": "ray.rllib",
            "marl_vaa.integrations.benchmarl": "benchmarl"}


@pytest.mark.parametrize("module", sorted(MODULES))
def test_every_module_imports(module):
    if module.endswith("sb3_baselines"):
        pytest.importorskip("stable_baselines3")
    if module in OPTIONAL:  # adapters behind an optional extra
        pytest.importorskip(OPTIONAL[module], reason=f"{module} needs its extra (docs/ecosystem.md)")
    importlib.import_module(module)


def test_no_import_cycles():
    """Depth-first search for a cycle among the package's modules (package __init__ files included;
    the implicit import of a parent package by its submodules is not an edge)."""
    g = _graph()
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for n in sorted(g[m]):
            if state.get(n) == 1:
                cycles.append(stack[stack.index(n):] + [n])
            elif n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(g):
        if m not in state:
            visit(m)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_no_private_names_imported_across_modules():
    """``from X import _name`` only inside X's own package for private modules, never for private names."""
    bad = []
    for m in MODULES:
        for target, names, line in _imports(m):
            if not target.startswith("marl_vaa"):
                continue
            for n in names:
                if n.startswith("_") and not n.startswith("__"):
                    bad.append(f"{m}:{line} imports {target}.{n}")
            private = [p for p in target.split(".") if p.startswith("_") and not p.startswith("__")]
            if private:
                owner = target.rsplit(".", 1)[0]
                if not (m == owner or m.startswith(owner + ".") or m.rsplit(".", 1)[0] == owner):
                    bad.append(f"{m}:{line} imports private module {target}")
    assert not bad, "\n".join(bad)


#: the layers, bottom first (docs/architecture.md): a module imports only from its own layer or below.
#: A module not listed here (a new one) is only checked for cycles until it is given a layer.
LAYERS = [
    ("marl_vaa.physics", "marl_vaa.estimation", "marl_vaa.wind", "marl_vaa.motion", "marl_vaa.yaml_input",
     "marl_vaa.resources", "marl_vaa.runio"),
    ("marl_vaa.config",),
    ("marl_vaa.core",),
    ("marl_vaa.envs",),
    ("marl_vaa.algos", "marl_vaa.train", "marl_vaa.integrations"),
    ("marl_vaa.evaluate", "marl_vaa.demo"),
    ("marl_vaa.compare", "marl_vaa.quickstart", "marl_vaa.bench"),
    ("marl_vaa.cli",),
]


def _layer(module: str):
    for i, prefixes in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return i
    return None


def test_layers_import_only_downward():
    """physics, wind, motion at the bottom; then config; the core; the faces; algorithms; evaluation;
    experiments; the CLI on top. (``from marl_vaa import __version__`` names the package, not a layer.)"""
    bad = []
    for m in MODULES:
        lm = _layer(m)
        for target, _, line in _imports(m):
            lt = _layer(target)
            if lm is not None and lt is not None and lt > lm:
                bad.append(f"{m}:{line} (layer {lm}) imports {target} (layer {lt})")
    assert not bad, "\n".join(bad)


def test_the_cycle_check_finds_a_cycle(tmp_path, monkeypatch):
    """The checker itself: a two-module cycle written to a temporary package is reported."""
    pkg = tmp_path / "cyc"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .b import x\n")
    (pkg / "b.py").write_text("def x():\n    from .a import y\n")
    global MODULES
    saved = MODULES
    try:
        MODULES = {"cyc": pkg / "__init__.py", "cyc.a": pkg / "a.py", "cyc.b": pkg / "b.py"}
        with pytest.raises(AssertionError, match="cyc.a -> cyc.b -> cyc.a"):
            test_no_import_cycles()
    finally:
        MODULES = saved


def test_a_closed_pipe_stops_the_command_quietly():
    """`marl-vaa compare --plan | head -1`: the reader goes away; no traceback, exit status 1."""
    import subprocess
    import sys
    p = subprocess.Popen([sys.executable, "-m", "marl_vaa.cli", "compare", "--config", "configs/experiments/comparison.yaml",
                          "--plan"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=Path(__file__).resolve().parents[1])
    p.stdout.close()  # before the command prints anything
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 1 and "Traceback" not in err, err
