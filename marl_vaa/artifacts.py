"""Run artefacts on disk: atomic writes (normal file permissions), checkpoints that keep the previous
good copy, the code version, YAML/JSON/CSV results, the progress-file reader and a lock for shared results."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import subprocess
import tempfile
from pathlib import Path
from typing import Any, Iterator, Optional

try:
    import fcntl
except ImportError:  # not POSIX: no inter-process lock (one process per output folder there)
    fcntl = None

import torch
import yaml

__all__ = ["run_folder", "atomic_write_bytes", "atomic_write_text", "atomic_torch_save", "torch_load", "DamagedFileError",
           "load_torch_file", "write_checkpoint", "read_checkpoint", "write_yaml", "write_json", "write_csv",
           "read_progress", "code_version", "note_code_version", "rng_state", "restore_rng_state", "RUN_ARTEFACTS",
           "check_folder", "run_meta", "exclusive"]

#: what a training run writes into its run directory (removed by ``--overwrite``, nothing else is)
RUN_ARTEFACTS = ("config.yaml", "code_version.txt", "progress.csv", "policy.pt", "checkpoints", "tb", "eval",
                 "sb3_ppo.zip", "sb3_ddpg.zip", "sb3_sac.zip", "sb3_dqn.zip")


def _umask() -> int:
    """The process umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | Path, data: bytes, keep_previous: Optional[str | Path] = None) -> None:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, fsync, then rename).

    The file gets the permissions a plain ``open(path, "w")`` would give (0666 minus the umask, e.g.
    0644), not the 0600 of a temporary file. ``keep_previous``: move the old ``path`` there first, so
    the last good copy survives (a crash between the two renames leaves only ``keep_previous``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o666 & ~_umask())
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        if keep_previous is not None and path.exists():
            os.replace(path, keep_previous)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def exclusive(path: str | Path) -> Iterator[None]:
    """Hold an exclusive lock named after ``path`` (the file ``<path>.lock``, left in place) while the block runs, so
    processes that share an output folder compute and write one result in turn: the second waits, then finds the
    first one's file. A no-op where ``fcntl`` is missing (not POSIX)."""
    if fcntl is None:
        yield
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + ".lock"), "a") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def run_folder(path: str | Path) -> Optional[Path]:
    """The run directory ``path`` names: itself if it is one (it holds a config.yaml), its folder if it is that
    run's own policy.pt; None otherwise (a policy file elsewhere, a policy name)."""
    p = Path(path)
    if p.is_dir():
        return p if (p / "config.yaml").is_file() else None
    return p.parent if p.name == "policy.pt" and p.is_file() and (p.parent / "config.yaml").is_file() else None


def run_meta(run_dir: str | Path) -> dict:
    """The meta data saved with ``run_dir/policy.pt`` ({} when there is no readable policy file)."""
    p = Path(run_dir) / "policy.pt"
    if not p.is_file():
        return {}
    try:
        data = torch.load(p, map_location="cpu", weights_only=True)
    except Exception:  # a corrupt file is an unfinished run
        return {}
    return data.get("meta", {}) if isinstance(data, dict) else {}


def check_folder(path: str | Path, what: str) -> Path:
    """``path`` as a Path if it is a folder or can be made one; ValueError naming ``what`` (such as ``--out``)
    when it is empty, when it, or a folder above it, is an existing file, or when nothing can be written where
    it would go."""
    if not str(path).strip():
        raise ValueError(f"{what}: an empty folder name; allowed: a folder path such as out/run")
    path = Path(path)
    for p in (path, *path.parents):
        if p.exists():
            if not p.is_dir():
                where = "" if p == path else f" (its parent {p} is a file)"
                raise ValueError(f"{what} {path}: not a folder{where}; allowed: a new or existing folder")
            try:  # can a folder be made there? (a probe, removed at once)
                os.rmdir(tempfile.mkdtemp(dir=p, prefix=".marl-vaa-probe-"))
            except OSError as e:
                raise ValueError(f"{what} {path}: cannot write in {p} ({e.strerror}); allowed: a folder you can "
                                 "write to") from None
            return path
    return path


def atomic_write_text(path: str | Path, text: str) -> None:
    """Atomic text write (UTF-8)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_torch_save(obj: Any, path: str | Path) -> None:
    """torch.save to a buffer, then an atomic write: a crash never leaves a half-written checkpoint."""
    buf = io.BytesIO()
    torch.save(obj, buf)
    atomic_write_bytes(path, buf.getvalue())


def torch_load(path: str | Path, map_location="cpu") -> Any:
    """Load a checkpoint written by :func:`atomic_torch_save` (full pickle: only load files you trust)."""
    return torch.load(path, map_location=map_location, weights_only=False)


class DamagedFileError(ValueError):
    """A run artefact that exists but cannot be read (truncated, random bytes, another format)."""


def load_torch_file(path: str | Path, what: str, map_location="cpu", weights_only: bool = False) -> Any:
    """``torch.load`` that turns a truncated or foreign file into one :class:`DamagedFileError` line
    ("PATH is not a readable WHAT (truncated: ...)")."""
    path = Path(path)
    try:
        return torch.load(path, map_location=map_location, weights_only=weights_only)
    except FileNotFoundError:
        raise
    except Exception as e:  # torch raises RuntimeError, UnpicklingError, EOFError, ... for damaged files
        with open(path, "rb") as f:
            head = f.read(4)
        size = path.stat().st_size
        if size == 0:
            why = "the file is empty"
        elif head != b"PK\x03\x04":
            why = f"not a torch file: it does not start like one ({size} bytes)"
        elif "central directory" in str(e) or isinstance(e, EOFError):
            why = f"truncated: the archive ends early ({size} bytes)"
        elif weights_only and "Weights only load failed" in str(e):
            why = "it holds Python objects beyond tensors and plain data (a training checkpoint, not a policy file?)"
        else:
            why = (str(e).strip().splitlines() or [type(e).__name__])[0][:120]
        raise DamagedFileError(f"{path} is not a readable {what} ({why})") from None


def write_checkpoint(data: bytes, folder: str | Path) -> Path:
    """Write checkpoint bytes to ``folder/latest.pt`` atomically, keeping the one it replaces as
    ``folder/previous.pt`` (the fallback of :func:`read_checkpoint`). Returns the latest path."""
    folder = Path(folder)
    latest = folder / "latest.pt"
    atomic_write_bytes(latest, data, keep_previous=folder / "previous.pt")
    return latest


def read_checkpoint(folder: str | Path, map_location="cpu", log=print) -> tuple[dict, Path]:
    """The newest readable checkpoint of ``folder``: ``latest.pt``, or ``previous.pt`` when the latest is
    missing or damaged (``log`` names the bad file). Returns (checkpoint dict, its path); raises
    FileNotFoundError when there is none and DamagedFileError when no copy is readable."""
    folder = Path(folder)
    errors = []
    for name in ("latest.pt", "previous.pt"):
        path = folder / name
        if not path.is_file():
            continue
        try:
            ck = load_torch_file(path, "checkpoint", map_location=map_location)
            if not isinstance(ck, dict) or "trainer" not in ck:
                raise DamagedFileError(f"{path} is not a marl-vaa training checkpoint (no trainer state)")
        except DamagedFileError as e:
            errors.append(str(e))
            continue
        if errors:
            log(f"warning: {errors[0]}; resuming from the previous checkpoint {path} instead")
        return ck, path
    if errors:
        raise DamagedFileError("; ".join(errors))
    raise FileNotFoundError(f"no checkpoint in {folder} (latest.pt / previous.pt)")


def rng_state() -> dict:
    """torch's global random-generator states, for a checkpoint: {"torch_rng", "cuda_rng"} (None without CUDA)."""
    return {"torch_rng": torch.get_rng_state(),
            "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None}


def restore_rng_state(d: dict) -> None:
    """Restore the states :func:`rng_state` put into the checkpoint dict ``d`` (CUDA's only where it has them)."""
    torch.set_rng_state(d["torch_rng"])
    if d.get("cuda_rng") is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(d["cuda_rng"])


def write_yaml(path: str | Path, data: dict) -> None:
    atomic_write_text(path, yaml.safe_dump(data, sort_keys=False))


def write_json(path: str | Path, data: Any) -> None:
    atomic_write_text(path, json.dumps(data, indent=1, default=float))


def write_csv(path: str | Path, rows: list[dict]) -> None:
    """Rows of dicts to CSV (the union of keys as header), atomically."""
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys)
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def read_progress(run_dir: str | Path) -> list[dict]:
    """The rows of ``run_dir/progress.csv`` as floats (nan where a value is empty or not a number);
    [] when the run has no progress file yet."""
    p = Path(run_dir) / "progress.csv"
    if not p.is_file():
        return []
    rows = []
    with open(p, newline="") as f:
        for r in csv.DictReader(f):
            row = {}
            for k, v in r.items():
                try:
                    row[k] = float(v)
                except (TypeError, ValueError):
                    row[k] = float("nan")
            rows.append(row)
    return rows


def code_version() -> str:
    """Git commit (with '-dirty' if the tree has changes) or the package version, then the torch and Python versions.

    The same config and seed give the same numbers with the same torch build; another build may differ in the
    last bits of a float and so, over a training run, in its numbers.
    """
    import platform

    import torch

    return f"{_package_version()}, torch {torch.__version__}, Python {platform.python_version()}"


def note_code_version(run_dir: Path) -> None:
    """Append :func:`code_version` to ``run_dir/code_version.txt`` unless it is already its last line.

    A run resumed with other code or another torch keeps the history: one line per version it ran under.
    """
    path = Path(run_dir) / "code_version.txt"
    lines = path.read_text().splitlines() if path.exists() else []
    now = code_version()
    if not lines or lines[-1] != now:
        atomic_write_text(path, "\n".join(lines + [now]) + "\n")


def _package_version() -> str:
    """Git commit (with '-dirty' if the tree has changes) or the package version."""
    from . import __version__

    root = Path(__file__).resolve().parent.parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5)
        if rev.returncode == 0:
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                                   capture_output=True, text=True, timeout=5).stdout.strip()
            return f"marl-vaa {__version__} git {rev.stdout.strip()}{'-dirty' if dirty else ''}"
    except (OSError, subprocess.SubprocessError):
        pass
    return f"marl-vaa {__version__}"
