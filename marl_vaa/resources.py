"""Files shipped inside the package: the training configs, experiment files and environment presets.

They are package data (``marl_vaa/configs/``, ``marl_vaa/presets/``), read through
``importlib.resources``, so they are found after a normal ``pip install`` as well as in a source
checkout (where the top-level ``configs/`` folder is the same files).
"""

from __future__ import annotations

import difflib
from importlib import resources
from pathlib import Path

__all__ = ["bundled_path", "find_config", "preset_path", "PRESETS", "CONFIGS"]

PRESETS = "presets"  #: package folder of the environment presets (<name>.yaml)
CONFIGS = "configs"  #: package folder of the training configs and experiments/ files


def bundled_path(*parts: str) -> Path:
    """Path of a file or folder shipped with the package, e.g. ``bundled_path("configs", "experiments",
    "quick.yaml")`` or ``bundled_path("presets")``. Raises FileNotFoundError naming it if it is absent."""
    ref = resources.files("marl_vaa").joinpath(*parts)
    path = Path(str(ref))
    if not path.exists():
        raise FileNotFoundError(f"marl_vaa has no bundled {'/'.join(parts)} (looked in {path})")
    return path


def preset_path(name: str) -> Path:
    """The bundled YAML file of environment preset ``name`` (may not exist: check ``.exists()``)."""
    return Path(str(resources.files("marl_vaa").joinpath(PRESETS, f"{name}.yaml")))


#: the bundled files a "did you mean" for each kind of config may suggest (globs under configs/)
CONFIG_KINDS = {"training": ("*.yaml",), "experiment": ("experiments/*.yaml",), None: ("*.yaml", "experiments/*.yaml")}


def find_config(path: str | Path, kind: str | None = None) -> Path:
    """A config or experiment file given by the user: ``path`` itself if it exists, else the bundled
    file of that name under ``configs/`` (so ``configs/experiments/quick.yaml`` and
    ``experiments/quick.yaml`` both work from any directory; so do ``mappo-paper-8`` without ``.yaml`` and, for
    ``kind`` experiment, ``quick``). FileNotFoundError names both places and the closest bundled file of ``kind``
    (``training``: configs/*.yaml, ``experiment``: configs/experiments/*.yaml, None: both), or every bundled file
    of that kind when none is close."""
    p = Path(path)
    if p.is_file():
        return p
    rel = p.parts[1:] if p.parts and p.parts[0] == CONFIGS else p.parts
    if not p.is_absolute() and rel:
        cand = Path(str(resources.files("marl_vaa").joinpath(CONFIGS, *rel)))
        if cand.is_file():
            return cand
        bare = [cand] + ([cand.parent / "experiments" / cand.name] if kind == "experiment" and len(rel) == 1 else [])
        for c in bare:  # a bundled file by its name alone: mappo-paper-8, or quick for an experiment
            if not c.suffix and c.with_suffix(".yaml").is_file():
                return c.with_suffix(".yaml")
    bundled = f" (nor bundled as {CONFIGS}/{'/'.join(rel)})" if not p.is_absolute() and rel else ""
    hint = ""
    if rel:  # the bundled file whose name is closest, e.g. configs/experiments/quick.yaml for "quick"
        root = bundled_path(CONFIGS)
        names = {f.stem: f.relative_to(root) for g in CONFIG_KINDS[kind] for f in sorted(root.glob(g))}
        close = difflib.get_close_matches(Path(rel[-1]).stem, list(names), n=1, cutoff=0.6)
        if close:
            hint = f"; did you mean {CONFIGS}/{names[close[0]].as_posix()}?"
        elif bundled:  # (a relative name, which may be a bundled one)
            hint = f"; allowed: an existing file or a bundled one, {', '.join(sorted(n.as_posix() for n in names.values()))}"
        stem = Path(rel[-1]).stem
        if kind == "training" and preset_path(stem).is_file():  # an environment preset given as a training config
            hint = (f"; {stem} is an environment preset: a training config names an algorithm too, e.g. "
                    f"{CONFIGS}/mappo-{stem}.yaml")
    raise FileNotFoundError(f"no config file at {p}{bundled}{hint} (bundled configs are in "
                            f"{bundled_path(CONFIGS)})")
