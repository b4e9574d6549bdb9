"""Bundled configs and presets are package data: they ship in the wheel and load from any directory."""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from marl_vaa.resources import bundled_path, find_config

ROOT = Path(__file__).resolve().parent.parent


def test_bundled_configs_are_the_checkout_configs():
    """In a checkout, configs/ and marl_vaa/configs are the same files (one of them a symlink)."""
    top = sorted(p.relative_to(ROOT / "configs").as_posix() for p in (ROOT / "configs").rglob("*.yaml"))
    assert top and top == sorted(p.relative_to(bundled_path("configs")).as_posix()
                                 for p in bundled_path("configs").rglob("*.yaml"))
    assert "experiments/quick.yaml" in top
    assert (ROOT / "configs" / "presets" / "paper-8.yaml").read_text() == bundled_path("presets", "paper-8.yaml").read_text()


def test_find_config_prefers_the_given_path_then_the_bundled_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert find_config("configs/mappo-paper-8.yaml") == bundled_path("configs", "mappo-paper-8.yaml")
    assert find_config("experiments/quick.yaml") == bundled_path("configs", "experiments", "quick.yaml")
    own = tmp_path / "configs" / "mappo-paper-8.yaml"
    own.parent.mkdir()
    own.write_text("algo: mappo\n")
    assert find_config("configs/mappo-paper-8.yaml") == Path("configs/mappo-paper-8.yaml")
    with pytest.raises(FileNotFoundError, match="no config file at nope.yaml"):
        find_config("nope.yaml")
    # a bundled file by its name alone (an experiment without its folder too)
    assert find_config("mappo-paper-8", "training") == bundled_path("configs", "mappo-paper-8.yaml")
    assert find_config("quick", "experiment") == bundled_path("configs", "experiments", "quick.yaml")
    # a bare or misspelt name is pointed at the closest bundled file
    with pytest.raises(FileNotFoundError, match=r"did you mean configs/experiments/quick\.yaml\?"):
        find_config("quick")
    with pytest.raises(FileNotFoundError, match=r"did you mean configs/mappo-paper-8\.yaml\?"):
        find_config("mappo-paper8.yaml")
    # only files of the kind asked for are suggested; a preset name given as a training config is named as one
    with pytest.raises(FileNotFoundError) as e:
        find_config("mappo-paper8.yaml", "experiment")
    assert "did you mean" not in str(e.value)
    # with nothing close, every bundled file of that kind is listed
    assert "allowed: an existing file or a bundled one, experiments/comparison.yaml" in str(e.value)
    assert "quick.yaml" in str(e.value) and "mappo-paper-8.yaml" not in str(e.value)
    with pytest.raises(FileNotFoundError, match=r"paper-8 is an environment preset: a training config names an "
                                                r"algorithm too, e\.g\. configs/mappo-paper-8\.yaml"):
        find_config("paper-8.yaml", "training")
    with pytest.raises(FileNotFoundError) as e:
        find_config("zzz.yaml")
    assert "did you mean" not in str(e.value)
    # kind None: both kinds are listed
    assert "beamgrad-paper-16.yaml" in str(e.value) and "experiments/quick.yaml" in str(e.value)


CHECK = """
import sys
from pathlib import Path
import marl_vaa
from marl_vaa.config import load_env_config, preset_names
from marl_vaa.resources import bundled_path, find_config
from marl_vaa.train import load_train_config, read_config_dir
assert Path(marl_vaa.__file__).resolve().is_relative_to(Path(sys.argv[1]).resolve()), marl_vaa.__file__
assert {"paper-16", "paper-8", "realistic-16", "realistic-8"} <= set(preset_names()), preset_names()
assert load_env_config("paper-16").n_uavs == 16
for algo in ("mappo", "ppo_la"):  # what the quickstart reads
    tc = load_train_config(read_config_dir() / f"{algo}-paper-8.yaml")
    assert tc.env_config().n_uavs == 8
assert load_train_config("configs/ppo_la-paper-16.yaml").env_config().n_uavs == 16
assert find_config("configs/experiments/quick.yaml").is_file()
print("ok", len(list(read_config_dir().glob("*.yaml"))))
"""


def test_a_built_wheel_holds_the_configs_and_loads_them_from_any_directory(tmp_path):
    """Build the wheel from a copy of the checkout, unpack it, import it from an unrelated directory."""
    pytest.importorskip("setuptools")
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in ("marl_vaa", "configs"):
        shutil.copytree(ROOT / name, src / name, symlinks=True, ignore=ignore)
    out = tmp_path / "wheel"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                        str(out), str(src)], capture_output=True, text=True, timeout=300)
    if r.returncode != 0 and "No module named pip" in r.stderr:
        pytest.skip("pip is not available")
    assert r.returncode == 0, r.stderr[-2000:]
    (whl,) = out.glob("marl_vaa-*.whl")
    names = set(zipfile.ZipFile(whl).namelist())
    expected = {f"marl_vaa/configs/{p.relative_to(ROOT / 'configs').as_posix()}"
                for p in (ROOT / "configs").glob("*.yaml")}
    expected |= {"marl_vaa/configs/experiments/quick.yaml", "marl_vaa/configs/experiments/paper.yaml",
                 "marl_vaa/presets/paper-8.yaml", "marl_vaa/presets/paper-16.yaml"}
    assert expected <= names, sorted(expected - names)
    site = tmp_path / "site"
    zipfile.ZipFile(whl).extractall(site)
    assert not (site / "marl_vaa" / "configs").is_symlink()  # real files in the installed package
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    r = subprocess.run([sys.executable, "-c", CHECK, str(site)], cwd=elsewhere, capture_output=True, text=True,
                       timeout=120, env={"PYTHONPATH": str(site), "OMP_NUM_THREADS": "1",
                                         "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)})
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.startswith("ok ")
