"""User input as YAML: mapping files and ``--set KEY=VALUE`` overrides, with one-line errors.

Every config file of the project (presets, environment files, training and experiment configs) is a
YAML mapping read by :func:`read_yaml_mapping`; every command-line ``--set`` goes through
:func:`apply_sets`. Both raise ``ValueError`` with one line that names the file or the item and what
is allowed, so the command-line entry points print it without a traceback.
"""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any, Iterable, Optional

import yaml

__all__ = ["read_yaml_mapping", "parse_yaml_mapping", "apply_sets", "parse_sets", "set_nested", "load_yaml"]


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 floats: ``1e-3`` and ``5E+4`` are numbers, not strings
    (YAML 1.1, which PyYAML follows, needs a dot: ``1.0e-3``)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                |[-+]?\.(?:inf|Inf|INF)
                |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def load_yaml(text: str) -> Any:
    """Parse one YAML document safely (YAML 1.2 floats such as ``1e-3``); raises yaml.YAMLError."""
    return yaml.load(text, Loader=_Loader)


def _yaml_error(err: yaml.YAMLError) -> str:
    mark = getattr(err, "problem_mark", None)
    problem = getattr(err, "problem", None) or str(err).splitlines()[0]
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    return f"{problem}{where}"


def parse_yaml_mapping(text: str, *, source: str, what: str = "config") -> dict:
    """The mapping in YAML ``text`` (an empty document is ``{}``); ``source`` names it in errors.

    Raises ValueError for a YAML syntax error or a document that is not a mapping (a list, a string).
    """
    try:
        data = load_yaml(text)
    except yaml.YAMLError as e:
        raise ValueError(f"{source}: not valid YAML ({_yaml_error(e)})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ValueError(f"{source}: expected a mapping of {what} fields ('key: value' lines), "
                         f"got a YAML {type(data).__name__}")
    bad = [k for k in data if not isinstance(k, str)]
    if bad:
        raise ValueError(f"{source}: {what} keys must be names, got {bad[0]!r}")
    return data


def read_yaml_mapping(path: str | Path, *, what: str = "config") -> dict:
    """Read the YAML mapping in file ``path``. Raises FileNotFoundError if it is missing and
    ValueError (one line, naming the file) for a syntax error or a document that is not a mapping."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no {what} file at {path}")
    return parse_yaml_mapping(path.read_text(encoding="utf-8"), source=str(path), what=what)


def set_nested(d: dict, dotted: str, value: Any) -> None:
    """``d['a']['b'] = value`` for the dotted key ``'a.b'`` (creating inner mappings)."""
    keys = dotted.split(".")
    if not all(keys):
        raise ValueError(f"--set {dotted}: empty key; expected dotted names such as train.lr")
    cur = d
    for k in keys[:-1]:
        if not isinstance(cur.setdefault(k, {}), dict):
            raise ValueError(f"--set {dotted}: {k!r} is not a mapping")
        cur = cur[k]
    cur[keys[-1]] = value


def _split(item: str) -> tuple[str, Any]:
    if not isinstance(item, str) or "=" not in item:
        raise ValueError(f"--set expects KEY=VALUE, got {item!r}")
    key, text = item.split("=", 1)
    try:
        value = load_yaml(text)
    except yaml.YAMLError as e:
        raise ValueError(f"--set {item}: the value is not valid YAML ({_yaml_error(e)})") from None
    return key.strip(), value


def apply_sets(data: dict, sets: Optional[Iterable[str]]) -> dict:
    """A deep copy of ``data`` with ``--set KEY=VALUE`` items applied (dotted keys, YAML values)."""
    data = copy.deepcopy(data)
    for item in sets or []:
        key, value = _split(item)
        set_nested(data, key, value)
    return data


def parse_sets(sets: Optional[Iterable[str]]) -> dict:
    """``['wind=dryden', 'wind_params.intensity=moderate']`` -> ``{'wind': 'dryden', 'wind_params':
    {'intensity': 'moderate'}}`` (YAML values); ValueError naming a malformed item."""
    return apply_sets({}, sets)
