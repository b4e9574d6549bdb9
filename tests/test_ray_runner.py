"""``marl-vaa compare --executor ray``: the same run folders, cells and report as the local executor,
resumption after an interrupted Ray run, and clear errors. The Ray tests run where Ray is installed
(.ci/run runs them in the [rllib] environment)."""
import copy
import importlib.util
import json
import re
import sys
from pathlib import Path

import pytest
import torch
import yaml

from marl_vaa import compare
from marl_vaa.bench.executors import TINY as EXECUTOR_BENCH_EXPERIMENT
from marl_vaa.experiments import Runner, load_experiment, run_finished
from marl_vaa.train import train

torch.set_num_threads(1)
HAS_RAY = importlib.util.find_spec("ray") is not None
needs_ray = pytest.mark.skipif(not HAS_RAY, reason="Ray not installed: pip install 'marl-vaa[ray]'")

TINY = copy.deepcopy(EXECUTOR_BENCH_EXPERIMENT)  #: the tiny experiment of the executor bench


def _config(tmp_path) -> Path:
    p = tmp_path / "tiny.yaml"
    p.write_text(yaml.safe_dump(TINY))
    return p


def _cells(out: Path) -> dict:
    """Every cell by (policy folder, scenario), without what differs between any two runs: timings, and
    the fingerprint of a trained policy's file (its meta holds the wall time; the weights are compared)."""
    res = {}
    for c in sorted((out / "cells").rglob("*.json")):
        d = json.loads(c.read_text())
        d.pop("eval_seconds", None)
        d.get("key", {}).pop("policy", None) if c.parent.name.startswith("mappo") else None
        for k in ("latency_ms_per_decision", "latency_ms_per_step"):
            d.get("summary", {}).pop(k, None)
        res[(c.parent.name, c.name.rsplit("-", 1)[0])] = d
    return res


def _weights(out: Path) -> dict:
    res = {}
    for p in sorted((out / "runs").glob("*/policy.pt")):
        data = torch.load(p, map_location="cpu", weights_only=True)
        res[p.parent.name] = {k: v for k, v in data["state_dict"].items()} if "state_dict" in data else data
    return res


def test_executor_errors_are_one_line(tmp_path):
    cfg = _config(tmp_path)
    with pytest.raises(SystemExit, match="--address needs --executor ray"):
        compare.main(["--config", str(cfg), "--out", str(tmp_path / "o"), "--address", "auto"])
    with pytest.raises(SystemExit):  # argparse names the allowed choices
        compare.main(["--config", str(cfg), "--executor", "dask"])
    if not HAS_RAY:
        with pytest.raises(SystemExit, match=r"--executor ray needs Ray: pip install 'marl-vaa\[ray\]'"):
            compare.main(["--config", str(cfg), "--out", str(tmp_path / "o"), "--executor", "ray"])


@pytest.fixture(scope="module")
def local_ray():
    import ray
    import ray.cloudpickle

    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the flaky trainer below, in the workers
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    yield ray
    ray.shutdown()


@needs_ray
def test_ray_and_local_give_the_same_runs_cells_and_report(tmp_path, local_ray):
    cfg = _config(tmp_path)
    compare.main(["--config", str(cfg), "--out", str(tmp_path / "local"), "--no-progress"])
    compare.main(["--config", str(cfg), "--out", str(tmp_path / "ray"), "--no-progress", "--executor", "ray"])
    local, remote = tmp_path / "local", tmp_path / "ray"
    assert _cells(local) == _cells(remote) and len(_cells(local)) >= 4
    wl, wr = _weights(local), _weights(remote)
    assert set(wl) == set(wr) == {"mappo-paper-8-s0", "mappo-paper-8-s1"}
    for run in wl:
        for k, v in wl[run].items():
            if isinstance(v, torch.Tensor):
                assert torch.equal(v, wr[run][k]), (run, k)
    assert sorted(p.name for p in (local / "runs" / "mappo-paper-8-s0").iterdir()) == \
        sorted(p.name for p in (remote / "runs" / "mappo-paper-8-s0").iterdir())

    def tables(report: Path) -> list[str]:  # result rows without the last column (latency); no run-time table,
        # no mean wall time per run in the budget table
        return [re.sub(r"; [\d.]+ s\b", "", ln.rstrip("|").rsplit("|", 1)[0]) for ln in report.read_text().splitlines()
                if ln.startswith("|") and "budget (" not in ln]

    assert tables(local / "report.md") == tables(remote / "report.md")
    assert "evaluated" in (remote / "report.md").read_text()


FAIL_ONCE = {"label": "mappo-paper-8-s1"}


def flaky_trainer(tc, resume_dir=None, progress=False, overwrite=False):
    """Trains like marl_vaa.train.train, but the first attempt at one run dies (an interrupted worker)."""
    marker = Path(tc.run_dir).parent.parent / f"attempt-{Path(tc.run_dir).name}"
    first = not marker.exists()
    marker.write_text("tried")
    if first and Path(tc.run_dir).name == FAIL_ONCE["label"]:
        raise KeyboardInterrupt("worker interrupted")
    return train(tc, resume_dir=resume_dir, progress=progress, overwrite=overwrite)


def counting_trainer(tc, resume_dir=None, progress=False, overwrite=False):
    calls = Path(tc.run_dir).parent.parent / "trained.txt"
    calls.write_text(calls.read_text() + Path(tc.run_dir).name + "\n" if calls.exists() else Path(tc.run_dir).name + "\n")
    return train(tc, resume_dir=resume_dir, progress=progress, overwrite=overwrite)


@needs_ray
def test_interrupted_ray_run_resumes(tmp_path, local_ray):
    from marl_vaa.experiments.ray_runner import RayRunner

    exp = load_experiment(_config(tmp_path))
    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match="1 of 2 training runs failed; finished ones are kept"):
        RayRunner(exp, out, trainer=flaky_trainer, log=lambda s: None).run()
    assert run_finished(out / "runs" / "mappo-paper-8-s0") and not run_finished(out / "runs" / "mappo-paper-8-s1")
    assert not (out / "cells").exists()
    runner = RayRunner(exp, out, trainer=counting_trainer, log=lambda s: None)
    runner.run()
    assert (out / "trained.txt").read_text() == "mappo-paper-8-s1\n"  # only the unfinished run is trained again
    n_cells = sum(folder != "_reference" for folder, _ in _cells(out))
    assert runner.cells.evaluated == n_cells == 7 and runner.cells.reused == 0
    # a third pass finds everything: nothing is sent to Ray
    again = RayRunner(exp, out, trainer=counting_trainer, evaluate=None, reference=None, log=lambda s: None)
    again.run()
    assert again.cells.evaluated == 0 and (out / "trained.txt").read_text() == "mappo-paper-8-s1\n"
    # and the local executor agrees with what the interrupted-then-resumed Ray run stored
    ref = tmp_path / "local"
    Runner(exp, ref, log=lambda s: None).run()
    assert _cells(ref) == _cells(out)


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@needs_ray
def test_docs_cluster_recipe_joins_a_started_head(tmp_path):
    """The recipe of docs/ecosystem.md on one machine: `ray start --head`, then compare --address."""
    import os
    import re
    import shlex
    import signal
    import subprocess

    docs = (Path(__file__).resolve().parents[1] / "docs" / "ecosystem.md").read_text()
    recipe = re.search(r"## Comparisons on a Ray cluster.*?```bash\n(.*?)```", docs, flags=re.S).group(1)
    lines = [ln for ln in recipe.splitlines() if ln and not ln.startswith("#")]
    head = next(ln for ln in lines if ln.startswith("ray start --head"))
    run = next(ln for ln in lines if ln.startswith("marl-vaa compare"))
    port = _free_port()
    bin_dir = Path(sys.executable).parent
    head_cmd = shlex.split(head.replace("6379", str(port))) + ["--block", "--include-dashboard=false",
                                                               "--disable-usage-stats"]
    head_cmd[0] = str(bin_dir / "ray")
    args = shlex.split(run.replace("HEAD_IP", "127.0.0.1").replace("6379", str(port)))
    args = [str(_config(tmp_path)) if a == "configs/experiments/quick.yaml" else
            str(tmp_path / "out") if a == "/shared/quick" else a for a in args]
    assert args[:2] == ["marl-vaa", "compare"] and "--address" in args
    proc = subprocess.Popen(head_cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        env = dict(os.environ, OMP_NUM_THREADS="1")
        res = subprocess.run([sys.executable, "-m", "marl_vaa.cli", *args[1:], "--no-progress"], env=env,
                             capture_output=True, text=True, timeout=400)
        assert res.returncode == 0, res.stderr[-2000:]
        assert (tmp_path / "out" / "report.md").is_file()
        assert "Ray tasks of 1 CPU(s)" in res.stdout + res.stderr
    finally:
        os.killpg(proc.pid, signal.SIGTERM)  # the head and the processes it started (its own session)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


@needs_ray
def test_ray_runner_skips_a_run_another_worker_trains(tmp_path, local_ray):
    """A run whose lock a live process holds: the Ray task neither trains it nor fails; its cells wait, and a
    full run says so in one line instead of writing a report (as with the local executor)."""
    import os
    import socket

    from marl_vaa.experiments.ray_runner import RayRunner

    exp = load_experiment(_config(tmp_path))
    out = tmp_path / "out"
    busy = out / "runs" / "mappo-paper-8-s1"
    lock = busy.with_name(busy.name + ".lock")
    lock.parent.mkdir(parents=True)
    lock.write_text(f"{socket.gethostname()} {os.getpid()}")  # held by a live process: this test
    logs = []
    runner = RayRunner(exp, out, trainer=train, log=logs.append)
    with pytest.raises(ValueError, match="being trained by another worker; their cells were left"):
        runner.run()
    assert runner.busy == {"mappo-paper-8-s1"} and not run_finished(busy)
    assert run_finished(out / "runs" / "mappo-paper-8-s0")
    assert any("mappo-paper-8-s1: skipped, being trained by another worker" in s for s in logs)
    assert any("left for a later pass" in s for s in logs)
    assert not (out / "cells" / "mappo-paper-8-s1").exists() and (out / "cells" / "mappo-paper-8-s0").is_dir()
    assert not (out / "report.md").exists()


@needs_ray
def test_ray_extend_gives_the_local_extension(tmp_path, local_ray):
    """--extend under Ray continues the finished runs as the local executor does: the same policies."""
    cfg = _config(tmp_path)
    longer = ["--set", "train_budget.mappo.total_env_steps=64"]
    for out, ex in (("local", []), ("ray", ["--executor", "ray"])):
        compare.main(["--config", str(cfg), "--out", str(tmp_path / out), "--no-progress"] + ex)
        with pytest.raises(SystemExit, match="--extend"):
            compare.main(["--config", str(cfg), "--out", str(tmp_path / out), "--no-progress"] + ex + longer)
        compare.main(["--config", str(cfg), "--out", str(tmp_path / out), "--no-progress", "--extend"] + ex + longer)
    wl, wr = _weights(tmp_path / "local"), _weights(tmp_path / "ray")
    assert set(wl) == set(wr) == {"mappo-paper-8-s0", "mappo-paper-8-s1"}
    for run in wl:
        for k, v in wl[run].items():
            if isinstance(v, torch.Tensor):
                assert torch.equal(v, wr[run][k]), (run, k)
    assert all(run_finished(tmp_path / "ray" / "runs" / r) for r in wr)
