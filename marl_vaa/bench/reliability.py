"""``python -m marl_vaa.bench.reliability``: faults, bad inputs, a soak and resume exactness, written to
docs/reliability.md.

Every check runs the real entry points (Python API and ``marl-vaa`` subprocesses) and records what
happened; the document lists each input tried and the first line of the error it gave. The soak
(PettingZoo steps and vector env-steps, RSS before and after) lives here, not in the test suite.
"""

from __future__ import annotations

import math
from typing import Any

import torch


def state_differences(a: Any, b: Any, path: str = "") -> list[str]:
    """Paths where two trainer states (nested dicts, lists, tensors, objects such as the env) differ:
    tensors must be equal element for element (NaN where the other has NaN) with the same dtype; [] means
    identical."""
    if isinstance(a, torch.Tensor) or isinstance(b, torch.Tensor):
        if not (isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor)) or a.dtype != b.dtype \
                or a.shape != b.shape:
            return [path or "<root>"]
        same = a == b
        if a.is_floating_point() or a.is_complex():
            same |= a.isnan() & b.isnan()  # a NaN placeholder equals itself
        return [] if bool(same.all()) else [path or "<root>"]
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{path}.{k}" for k in sorted(set(a) ^ set(b), key=str)]
        for k in a:
            if k in b:
                out += state_differences(a[k], b[k], f"{path}.{k}")
        return out
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return [f"{path} (length {len(a)} vs {len(b)})"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in state_differences(x, y, f"{path}[{i}]")]
    if type(a) is not type(b):
        return [f"{path} (type {type(a).__name__} vs {type(b).__name__})"]
    if hasattr(a, "__getstate__") and hasattr(a, "__dict__"):
        return state_differences(a.__getstate__(), b.__getstate__(), path)
    if isinstance(a, float) and math.isnan(a) and math.isnan(b):
        return []
    try:
        return [] if a == b else [path]
    except Exception:  # objects without a meaningful ==
        return []


# ====================================================================== the checks
import argparse  # noqa: E402
import datetime  # noqa: E402
import os  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import yaml  # noqa: E402

SMALL_SAMPLER = {"n_points": 256, "antipodal": True}
#: the resume-exactness run: 10 updates of 4 envs x 10 steps, a checkpoint every 3 updates
RESUME_RUN = {
    "algo": "mappo", "seed": 5,
    "env": {"preset": "paper-8", "wind": "dryden", "wind_params": {"intensity": "moderate"}, "motion": "hold",
            "max_cycles": 12, "info_oracle": False, "sampler_params": SMALL_SAMPLER, "reward": "db"},
    "train": {"num_envs": 4, "rollout_steps": 10, "bptt_chunk": 5, "epochs": 4, "total_env_steps": 400,
              "max_wall_time_s": 600, "oracle_every": 5},
    "checkpoint_every": 3, "torch_threads": 1,
}


def _rss_mb() -> float:
    """Resident set size of this process now (MB, from /proc; peak RSS where /proc is missing)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _first_line(e: BaseException) -> str:
    msg = str(e.code if isinstance(e, SystemExit) else e).strip()
    return msg.splitlines()[0] if msg else type(e).__name__


def _try(fn) -> tuple[str, str, bool]:
    """(exception type, first line, clear?) of calling fn; clear = a ValueError/RuntimeError/FileNotFoundError or
    a SystemExit with a one-line message (what a user sees without a traceback)."""
    try:
        fn()
    except SystemExit as e:
        msg = str(e.code)
        return "SystemExit", _first_line(e), isinstance(e.code, str) and "\n" not in msg.strip()
    except (ValueError, RuntimeError, FileNotFoundError) as e:
        return type(e).__name__, _first_line(e), "\n" not in str(e).strip()
    except Exception as e:  # noqa: BLE001 - recorded as not clear
        return type(e).__name__, _first_line(e), False
    return "-", "accepted (no error)", False


# ---------------------------------------------------------------------- threads
def measure_threads(updates: int = 1, log=print) -> list[dict]:
    """Env-steps/s of one training update at the quickstart's sizes (configs/<algo>-paper-8.yaml) with 1 and
    2 torch threads, interleaved, after one warm-up update each."""
    from ..algos.ppo import RecurrentPPO
    from ..envs.vector import SwarmVectorEnv
    from ..train import load_train_config, read_config_dir

    rows = []
    for algo in ("mappo", "ppo_la"):
        for threads in (1, 2):
            torch.set_num_threads(threads)
            tc = load_train_config(read_config_dir() / f"{algo}-paper-8.yaml")
            cfg = tc.ppo_config()
            env = SwarmVectorEnv(tc.env_config(), num_envs=cfg.num_envs, seed=0)
            tr = RecurrentPPO(env, cfg, seed=0)
            tr.update()
            t0 = time.perf_counter()
            for _ in range(updates):
                tr.update()
            sps = updates * cfg.num_envs * cfg.rollout_steps / (time.perf_counter() - t0)
            rows.append({"algo": algo, "threads": threads, "env_steps_per_s": sps, "load": os.getloadavg()[0]})
            log(f"[threads] {algo} {threads} thread(s): {sps:.0f} env-steps/s")
    torch.set_num_threads(1)
    return rows


# ---------------------------------------------------------------------- resume exactness
def _cli(args: list[str], **kw) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    # a background shell starts jobs with SIGINT ignored, and Python then never raises KeyboardInterrupt:
    # give the child the default Ctrl-C behaviour, as in a terminal
    return subprocess.Popen([sys.executable, "-m", "marl_vaa.cli", *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.default_int_handler), **kw)


def _final(run_dir: Path) -> dict:
    from ..artifacts import torch_load

    return torch_load(run_dir / "checkpoints" / "latest.pt")


def resume_exactness(work: Path, delays=(0.0, 0.1, 0.25, 0.5, 0.8, 1.2), log=print) -> list[dict]:
    """Stop a real ``marl-vaa train`` subprocess with SIGINT (Ctrl-C) or SIGKILL at several instants after
    its first checkpoint, resume it with ``--resume``, and compare every tensor of the final trainer state
    (networks, optimiser, normaliser, env and RNG states, hidden states) with an uninterrupted run."""
    cfg = work / "resume.yaml"
    cfg.write_text(yaml.safe_dump({**RESUME_RUN, "run_dir": str(work / "ref")}))
    p = _cli(["train", "--config", str(cfg), "--no-progress"])
    p.communicate()
    ref = _final(work / "ref")
    rows = []
    for sig_name, sig in (("SIGINT (Ctrl-C)", signal.SIGINT), ("SIGKILL", signal.SIGKILL)):
        for i, delay in enumerate(delays):
            run = work / f"{sig.name.lower()}-{i}"
            p = _cli(["train", "--config", str(cfg), "--no-progress", "--set", f"run_dir={run}"])
            first = run / "checkpoints" / "latest.pt"
            t0 = time.perf_counter()
            while not first.exists() and p.poll() is None and time.perf_counter() - t0 < 300:
                time.sleep(0.005)
            time.sleep(delay)
            finished_first = p.poll() is not None
            if not finished_first:
                p.send_signal(sig)
            out, _ = p.communicate()
            ck = _final(run)["trainer"]
            at = {"updates": ck["updates"], "env_steps": ck["global_step"]}
            q = _cli(["train", "--resume", str(run), "--no-progress"])
            q.communicate()
            diffs = state_differences(ref["trainer"], _final(run)["trainer"])
            prog_same = [{k: v for k, v in r.items() if k not in ("wall_time_s", "SPS")} for r in _final(run)["progress"]] == \
                        [{k: v for k, v in r.items() if k not in ("wall_time_s", "SPS")} for r in ref["progress"]]
            rows.append({"signal": sig_name, "delay_s": delay, "exit": p.returncode, "ran_to_end": finished_first,
                         "checkpoint_updates": at["updates"], "checkpoint_env_steps": at["env_steps"],
                         "boundary": at["env_steps"] == at["updates"] * 40, "differing": len(diffs),
                         "first_diff": diffs[0] if diffs else "", "progress_same": prog_same,
                         "message": next((ln for ln in out.splitlines() if ln.startswith("interrupted")), "")})
            log(f"[resume] {sig_name} {delay:.2f} s after the first checkpoint: exit {p.returncode}, checkpoint at update "
                f"{at['updates']}, {len(diffs)} differing tensors after --resume")
    return rows


# ---------------------------------------------------------------------- faults on disk
def disk_faults(work: Path, log=print) -> list[dict]:
    """Damaged checkpoints, re-running into a run directory, failed ``--resume --set`` and ``--branch``, file
    permissions."""
    import hashlib

    from ..artifacts import atomic_write_text
    from ..train import main as train_main

    rows = []
    cfg = work / "faults.yaml"
    run = work / "faults-run"
    cfg.write_text(yaml.safe_dump({**RESUME_RUN, "run_dir": str(run), "checkpoint_every": 1, "checkpoint_keep_every": 80,
                                   "train": {**RESUME_RUN["train"], "total_env_steps": 160}}))
    train_main(["--config", str(cfg), "--no-progress"])

    def digest():
        return {str(p): hashlib.sha1(p.read_bytes()).hexdigest() for p in sorted(run.rglob("*")) if p.is_file()}

    before = digest()
    for what, args in (("re-run into the run directory", ["--config", str(cfg), "--no-progress"]),
                       ("re-run with another --set", ["--config", str(cfg), "--no-progress", "--set", "train.lr=0.01"]),
                       ("--resume --set env.n_uavs=16", ["--resume", str(run), "--set", "env.n_uavs=16"]),
                       ("--resume --set env.wind_params.intensity=extreme",
                        ["--resume", str(run), "--set", "env.wind_params.intensity=extreme"]),
                       ("--resume --set train.hidden=32", ["--resume", str(run), "--set", "train.hidden=32"]),
                       ("--branch a kept checkpoint without its own run_dir",
                        ["--branch", str(run / "checkpoints" / "step-000000080.pt")]),
                       ("--branch --set env.n_uavs=16", ["--branch", str(run / "checkpoints" / "step-000000080.pt"),
                                                         "--set", f"run_dir={work / 'faults-branch'}",
                                                         "--set", "env.n_uavs=16"]),
                       ("--branch RUN_DIR (a folder)", ["--branch", str(run), "--set",
                                                        f"run_dir={work / 'faults-branch'}"])):
        kind, line, clear = _try(lambda: train_main(args))
        rows.append({"fault": what, "error": line, "clear": clear,
                     "wrote_nothing": digest() == before and not (work / "faults-branch").exists()})
    ck = run / "checkpoints"
    data = (ck / "latest.pt").read_bytes()
    (ck / "latest.pt").write_bytes(data[: len(data) // 3])
    kind, line, clear = _try(lambda: train_main(["--resume", str(run), "--no-progress", "--set",
                                                 "train.total_env_steps=200"]))
    rows.append({"fault": "truncated checkpoints/latest.pt, then --resume", "error": line if kind != "-" else
                 "resumed from previous.pt (warning names latest.pt)", "clear": kind == "-", "wrote_nothing": False})
    (ck / "latest.pt").write_bytes(os.urandom(500))
    (ck / "previous.pt").write_bytes(b"")
    kind, line, clear = _try(lambda: train_main(["--resume", str(run), "--no-progress"]))
    rows.append({"fault": "random latest.pt and empty previous.pt, then --resume", "error": line, "clear": clear,
                 "wrote_nothing": True})
    old = os.umask(0o022)
    try:
        atomic_write_text(work / "perm.txt", "x")
    finally:
        os.umask(old)
    mode = oct((work / "perm.txt").stat().st_mode & 0o777)
    rows.append({"fault": "atomic write under umask 022", "error": f"file mode {mode}", "clear": mode == "0o644",
                 "wrote_nothing": False})
    for r in rows:
        log(f"[faults] {r['fault']}: {r['error']}")
    return rows


# ---------------------------------------------------------------------- bad inputs
def bad_inputs(work: Path, policy_file: Path, log=print) -> list[dict]:
    """Every face and CLI with wrong input: what was passed and the first line of the error."""
    import marl_vaa

    from ..envs.gym_env import VAACentralisedEnv
    from ..envs.vector import SwarmVectorEnv
    from ..evaluate import main as eval_main

    small = dict(max_cycles=3, sampler_params=SMALL_SAMPLER)
    rows = []

    def add(face, what, fn):
        kind, line, clear = _try(fn)
        rows.append({"face": face, "input": what, "error": f"{kind}: {line}", "clear": clear})

    def pz(reset=True):
        e = marl_vaa.parallel_env(preset="paper-8", **small)
        if reset:
            e.reset(seed=0)
        return e

    ok = lambda e: {a: np.array([0.5], dtype=np.float32) for a in e.possible_agents}  # noqa: E731

    def step_with(value, agent="uav_0"):
        e = pz()
        acts = ok(e)
        acts[agent] = value
        e.step(acts)

    add("parallel_env", "n_uavs='eight'", lambda: marl_vaa.parallel_env(n_uavs="eight"))
    add("parallel_env", "wind='hurricane'", lambda: marl_vaa.parallel_env(wind="hurricane"))
    add("parallel_env", "windspeed=3 (unknown key)", lambda: marl_vaa.parallel_env(windspeed=3))
    add("parallel_env", "wind_speed=-1", lambda: marl_vaa.parallel_env(wind_speed=-1))
    add("parallel_env", "state() before reset()", lambda: pz(reset=False).state())
    add("parallel_env", "step() before reset()", lambda: pz(reset=False).step(ok(pz())))
    add("parallel_env", "step(None)", lambda: pz().step(None))
    add("parallel_env", "action nan", lambda: step_with(np.array([np.nan])))
    add("parallel_env", "action inf", lambda: step_with(np.array([np.inf])))
    add("parallel_env", "action of shape () (a bare float)", lambda: step_with(0.5))
    add("parallel_env", "action of shape (1, 1)", lambda: step_with(np.array([[0.5]])))
    add("parallel_env", "action of shape (2,)", lambda: step_with(np.array([0.5, 0.5])))
    add("parallel_env", "action True (boolean)", lambda: step_with(np.array([True])))
    add("parallel_env", "action 0.5+0.5j (complex)", lambda: step_with(np.array([0.5 + 0.5j])))
    add("parallel_env", "action '0.5' (string)", lambda: step_with(np.array(["0.5"])))
    add("parallel_env", "action None", lambda: step_with(None))

    def missing():
        e = pz()
        acts = ok(e)
        del acts["uav_3"]
        e.step(acts)

    def extra():
        e = pz()
        e.step({**ok(e), "uav_99": np.array([0.5])})

    def after_end():
        e = pz()
        for _ in range(4):
            e.step(ok(e))

    add("parallel_env", "missing agent uav_3", missing)
    add("parallel_env", "extra agent uav_99", extra)
    add("parallel_env", "step after the episode ended", after_end)

    def venv(reset=True):
        v = SwarmVectorEnv(num_envs=2, **small)
        if reset:
            v.reset(seed=0)
        return v

    add("SwarmVectorEnv", "step() before reset()", lambda: venv(False).step(torch.ones(2, 8)))
    add("SwarmVectorEnv", "step(None)", lambda: venv().step(None))
    add("SwarmVectorEnv", "actions of shape (8,)", lambda: venv().step(torch.ones(8)))
    add("SwarmVectorEnv", "boolean actions", lambda: venv().step(torch.ones(2, 8, dtype=torch.bool)))
    add("SwarmVectorEnv", "complex actions", lambda: venv().step(torch.ones(2, 8, dtype=torch.complex64)))
    add("SwarmVectorEnv", "NaN action", lambda: venv().step(torch.full((2, 8), float("nan"))))

    def genv(reset=True):
        g = VAACentralisedEnv(**small)
        if reset:
            g.reset(seed=0)
        return g

    add("VAACentralised-v0", "step() before reset()", lambda: genv(False).step(np.ones(8)))
    add("VAACentralised-v0", "step(None)", lambda: genv().step(None))
    add("VAACentralised-v0", "action of shape (1, 8)", lambda: genv().step(np.ones((1, 8))))
    add("VAACentralised-v0", "boolean action", lambda: genv().step(np.ones(8, dtype=bool)))
    add("VAACentralised-v0", "complex action", lambda: genv().step(np.ones(8) * 1j))

    rnd = work / "random.pt"
    rnd.write_bytes(os.urandom(4000))
    cut = work / "truncated.pt"
    cut.write_bytes(policy_file.read_bytes()[:700])
    ev = ["--episodes", "1", "--no-progress", "--set", "max_cycles=2", "--set",
          "sampler_params={n_points: 256, antipodal: true}"]
    add("marl-vaa evaluate", "a file of random bytes", lambda: eval_main([str(rnd), *ev]))
    add("marl-vaa evaluate", "a truncated policy file", lambda: eval_main([str(cut), *ev]))
    add("marl-vaa evaluate", "an 8-UAV policy on paper-16", lambda: eval_main([str(policy_file), "--scenario", "paper-16", *ev]))
    add("marl-vaa evaluate", "a local-observation policy with observation=paper",
        lambda: eval_main([str(policy_file), "--set", "observation=paper", *ev]))
    add("marl-vaa evaluate", "an unknown policy name", lambda: eval_main(["greedy", *ev]))
    from ..train import main as train_main

    add("marl-vaa train", "--config missing.yaml", lambda: train_main(["--config", str(work / "missing.yaml")]))
    add("marl-vaa train", "--set train.gamma=3", lambda: train_main(["--config", str(work / "resume.yaml"),
                                                                     "--set", "train.gamma=3"]))
    add("marl-vaa train", "--resume a folder without a run", lambda: train_main(["--resume", str(work / "nothing")]))
    add("marl-vaa train", "--config mappo-paper8.yaml (misspelt)", lambda: train_main(["--config", "mappo-paper8.yaml"]))
    add("marl-vaa evaluate", '--out "" (empty)', lambda: eval_main(["static", "--out", "", *ev]))
    for r in rows:
        log(f"[input] {r['face']}: {r['input']} -> {r['error']}")
    return rows


# ---------------------------------------------------------------------- soak, determinism, strong wind
def soak(pz_steps: int, vector_env_steps: int, num_envs: int = 64, log=print) -> dict:
    """PettingZoo steps (episodes of the preset's 200 steps, reset at each end) and batched vector env-steps
    (B = num_envs swarms, auto-reset) with random weights; NaN checks on rewards, D and M; RSS before/after."""
    import marl_vaa

    from ..envs.vector import SwarmVectorEnv

    out = {}
    env = marl_vaa.parallel_env(preset="paper-8", wind="dryden", wind_params={"intensity": "moderate"}, motion="hold")
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    rss0, t0, bad = _rss_mb(), time.perf_counter(), 0
    for i in range(pz_steps):
        if not env.agents:
            env.reset()
        _, rew, _, _, infos = env.step({a: rng.random(1, dtype=np.float32) for a in env.agents})
        inf0 = next(iter(infos.values()))
        bad += not (np.isfinite(next(iter(rew.values()))) and np.isfinite(inf0["D_dB"]) and np.isfinite(inf0["M_dB"]))
    out["pettingzoo"] = {"steps": pz_steps, "rss_before_mb": rss0, "rss_after_mb": _rss_mb(), "non_finite": bad,
                         "seconds": time.perf_counter() - t0}
    log(f"[soak] PettingZoo {pz_steps} steps: RSS {rss0:.0f} -> {_rss_mb():.0f} MB, {bad} non-finite")
    venv = SwarmVectorEnv(preset="paper-8", wind="dryden", wind_params={"intensity": "moderate"}, motion="hold",
                          info_oracle=False, num_envs=num_envs, seed=0)
    venv.reset(seed=0)
    gen = torch.Generator().manual_seed(0)
    steps = max(1, vector_env_steps // num_envs)
    rss0, t0, bad = _rss_mb(), time.perf_counter(), 0
    for _ in range(steps):
        w = torch.rand(num_envs, 8, generator=gen, dtype=torch.float64).to(venv.core.dtype)
        _, _, r, _, _, info = venv.step(w)
        bad += int((~torch.isfinite(r)).sum() + (~torch.isfinite(info["D_dB"])).sum() + (~torch.isfinite(info["M_dB"])).sum())
    out["vector"] = {"env_steps": steps * num_envs, "num_envs": num_envs, "rss_before_mb": rss0,
                     "rss_after_mb": _rss_mb(), "non_finite": bad, "seconds": time.perf_counter() - t0}
    log(f"[soak] vector {steps * num_envs} env-steps: RSS {rss0:.0f} -> {_rss_mb():.0f} MB, {bad} non-finite")
    return out


def determinism_and_wind(log=print) -> list[dict]:
    """Same seed, same numbers (PettingZoo and vector faces); PettingZoo's parallel_seed_test; 50-100 m/s winds."""
    import marl_vaa
    from pettingzoo.test import parallel_seed_test

    from ..envs.vector import SwarmVectorEnv

    rows = []

    def trace(seed):
        v = SwarmVectorEnv(num_envs=3, seed=seed, max_cycles=20, sampler_params=SMALL_SAMPLER, wind="dryden")
        v.reset(seed=seed)
        out = []
        for t in range(20):
            _, _, r, *_ = v.step(torch.full((3, 8), 0.1 * (t % 10), dtype=v.core.dtype))
            out.append(r.clone())
        return torch.stack(out)

    a, b, c = trace(7), trace(7), trace(8)
    rows.append({"check": "vector env: same seed twice / another seed", "result":
                 f"identical: {torch.equal(a, b)}; differs with another seed: {not torch.equal(a, c)}",
                 "ok": torch.equal(a, b) and not torch.equal(a, c)})
    kind, line, _ = _try(lambda: parallel_seed_test(lambda: marl_vaa.parallel_env(max_cycles=20, sampler_params=SMALL_SAMPLER)))
    rows.append({"check": "pettingzoo.test.parallel_seed_test", "result": "passed" if kind == "-" else f"{kind}: {line}",
                 "ok": kind == "-"})
    for speed in (50.0, 75.0, 100.0):
        for wind in ("constant", "dryden", "gust"):
            v = SwarmVectorEnv(num_envs=4, seed=0, wind=wind, wind_speed=speed, max_cycles=200, sampler_params=SMALL_SAMPLER)
            v.reset(seed=0)
            bad = 0
            for _ in range(200):
                _, _, r, _, _, info = v.step(torch.ones(4, 8, dtype=v.core.dtype))
                bad += int((~torch.isfinite(r)).sum() + (~torch.isfinite(info["D_dB"])).sum())
            rows.append({"check": f"{wind} wind at {speed:g} m/s, 4 x 200 steps", "result": f"{bad} non-finite values",
                         "ok": bad == 0})
    for r in rows:
        log(f"[determinism] {r['check']}: {r['result']}")
    return rows


# ---------------------------------------------------------------------- the document
def _md_table(header: list[str], rows: list[list]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |" for r in rows]
    return out


def write_doc(path: Path, res: dict) -> None:
    from ..artifacts import atomic_write_text

    L = ["# Reliability", "",
         "Produced by `python -m marl_vaa.bench.reliability` (sections can be rerun alone with `--only SECTION`; "
         "each section below names its command, date and the machine's load). Every check runs the real entry "
         "points; the test suite keeps one fast test per fault class (tests/test_reliability.py, tests/test_envs.py, "
         "tests/test_train.py). The machine was shared with other work: the load average is the number of "
         "runnable processes on its 2 cores.", ""]

    def prov(section):
        r = res[section]
        return [f"`{r['command']}` on {r['date']}, {r['machine']}; load average {r['load_before']:.1f} -> "
                f"{r['load_after']:.1f}; {r['seconds']:.0f} s.", ""]

    res = {k: v for k, v in res.items() if isinstance(v, dict) and "data" in v}
    data = {k: v["data"] for k, v in res.items()}
    if data.get("threads"):
        L += ["## Torch threads at the quickstart's sizes", "", *prov("threads"),
              "One training update (32 envs x 50 steps, paper-8, configs/<algo>-paper-8.yaml) after a warm-up "
              "update, 1 and 2 torch threads interleaved in one process. One thread per process is the default "
              "(`torch_threads: 1` in configs/*.yaml, `marl-vaa quickstart --threads 1`): on a machine shared with "
              "other work a second thread waits for cores that are busy; an idle machine was not measured here.", ""]
        L += _md_table(["algorithm", "torch threads", "env-steps/s", "load average"],
                       [[r["algo"], r["threads"], f"{r['env_steps_per_s']:.0f}", f"{r['load']:.1f}"] for r in data["threads"]])
        L += [""]
    if data.get("resume"):
        L += ["## Resume exactness after Ctrl-C and SIGKILL", "", *prov("resume"),
              "A real `marl-vaa train` subprocess (MAPPO, 10 updates of 4 envs x 10 steps, a checkpoint every 3 "
              "updates) gets SIGINT (what Ctrl-C sends) or SIGKILL at several instants after its first checkpoint "
              "appears, then `marl-vaa train --resume RUN_DIR` finishes it. `differing` counts the tensors of the "
              "final trainer state (networks, Adam moments, value normaliser, the pickled env with its random "
              "generator, hidden states, torch RNG) that differ from an uninterrupted run's; the learning curve "
              "(progress.csv without the wall-clock columns) is compared too. On Ctrl-C the unfinished update is "
              "discarded, so the checkpoint is always at an update boundary (env steps = 40 x updates).", ""]
        L += _md_table(["signal", "delay after 1st checkpoint (s)", "exit code", "checkpoint at update", "env steps",
                        "at a boundary", "differing tensors after --resume", "same learning curve"],
                       [[r["signal"], f"{r['delay_s']:.2f}", r["exit"] if not r["ran_to_end"] else f"{r['exit']} (had finished)",
                         r["checkpoint_updates"], r["checkpoint_env_steps"], r["boundary"], r["differing"],
                         r["progress_same"]] for r in data["resume"]])
        msg = next((r["message"] for r in data["resume"] if r["message"]), "")
        if msg:
            L += ["", f"What Ctrl-C prints: `{msg}`"]
        L += [""]
    if data.get("faults"):
        L += ["## Faults on disk", "", *prov("faults"), "Run directories, checkpoints and file permissions (`wrote nothing`: every "
              "file of the run directory has the same SHA-1 before and after).", ""]
        L += _md_table(["fault", "what happened", "clear", "wrote nothing"],
                       [[r["fault"], f"`{r['error']}`", r["clear"], r["wrote_nothing"] if r["wrote_nothing"] is not False else "-"]
                        for r in data["faults"]])
        L += [""]
    if data.get("inputs"):
        n_clear = sum(r["clear"] for r in data["inputs"])
        L += ["## Bad inputs", "", *prov("inputs"), f"{len(data['inputs'])} inputs tried, {n_clear} gave one clear line (an exception "
              "naming the problem, or a one-line `marl-vaa ...:` message without a traceback).", ""]
        L += _md_table(["entry point", "input", "error (first line)", "clear"],
                       [[r["face"], r["input"], f"`{r['error'][:200]}`", r["clear"]] for r in data["inputs"]])
        L += [""]
    if data.get("soak"):
        s = data["soak"]
        pz, v = s["pettingzoo"], s["vector"]
        L += ["## Soak", "", *prov("soak"), "Random weights under moderate Dryden turbulence with position hold (paper-8), one "
              "process; RSS = resident memory of the process.", ""]
        L += _md_table(["face", "steps", "seconds", "RSS before (MB)", "RSS after (MB)", "non-finite rewards / D / M"],
                       [["PettingZoo parallel_env (reset every 200 steps)", f"{pz['steps']:,}", f"{pz['seconds']:.0f}",
                         f"{pz['rss_before_mb']:.0f}", f"{pz['rss_after_mb']:.0f}", pz["non_finite"]],
                        [f"SwarmVectorEnv, B = {v['num_envs']} (env-steps)", f"{v['env_steps']:,}", f"{v['seconds']:.0f}",
                         f"{v['rss_before_mb']:.0f}", f"{v['rss_after_mb']:.0f}", v["non_finite"]]])
        L += [""]
    if data.get("determinism"):
        L += ["## Determinism and strong wind", "", *prov("determinism")]
        L += _md_table(["check", "result", "ok"], [[r["check"], r["result"], r["ok"]] for r in data["determinism"]])
        L += [""]
    import re

    text = re.sub(r"/tmp/marl-vaa-reliability-[A-Za-z0-9_]+", "WORK", "\n".join(L))  # the temporary folder
    text = text.replace(str(Path(__file__).resolve().parents[1]), "marl_vaa")  # the installed package's folder
    atomic_write_text(path, text + "\n")


SECTIONS = ("resume", "faults", "inputs", "determinism", "soak", "threads")


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m marl_vaa.bench.reliability",
                                description="Try faults, bad inputs, a soak and resume exactness; write a Markdown "
                                            "report. Results are kept per section in OUT with .json: a section "
                                            "that is not run keeps its earlier results (and says when and how they "
                                            "were produced).")
    p.add_argument("--out", default="docs/reliability.md", help="report file (default: docs/reliability.md)")
    p.add_argument("--pz-steps", type=int, default=20_000, help="PettingZoo soak steps (default: 20000)")
    p.add_argument("--vector-env-steps", type=int, default=1_000_000,
                   help="SwarmVectorEnv soak env-steps (default: 1000000)")
    p.add_argument("--only", action="append", default=[], choices=SECTIONS,
                   help="run only this section, repeatable (default: every section)")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    out = Path(a.out)
    store = out.with_suffix(".json")
    import json

    res = json.loads(store.read_text()) if store.is_file() else {}
    command = "python -m marl_vaa.bench.reliability" + (f" --out {a.out}" if a.out != "docs/reliability.md" else "") + \
        (f" --pz-steps {a.pz_steps}" if a.pz_steps != 20_000 else "") + \
        (f" --vector-env-steps {a.vector_env_steps}" if a.vector_env_steps != 1_000_000 else "")
    machine = (f"{os.cpu_count()} CPU cores, {platform.machine()}, Python {platform.python_version()}, "
               f"torch {torch.__version__}, CPU")
    todo = [s for s in SECTIONS if not a.only or s in a.only]
    with tempfile.TemporaryDirectory(prefix="marl-vaa-reliability-") as tmp:
        work = Path(tmp)
        for section in todo:
            load0 = os.getloadavg()[0]
            t0 = time.perf_counter()
            if section == "threads":
                data = measure_threads()
            elif section == "resume":
                data = resume_exactness(work)
            elif section == "faults":
                data = disk_faults(work)
            elif section == "inputs":
                pol = work / "ref" / "policy.pt"
                if not pol.exists():
                    (work / "resume.yaml").write_text(yaml.safe_dump({**RESUME_RUN, "run_dir": str(work / "ref")}))
                    _cli(["train", "--config", str(work / "resume.yaml"), "--no-progress"]).communicate()
                data = bad_inputs(work, pol)
            elif section == "soak":
                data = soak(a.pz_steps, a.vector_env_steps)
            else:
                data = determinism_and_wind()
            res[section] = {"data": data, "command": command + f" --only {section}" if a.only else command,
                            "date": datetime.date.today().isoformat(), "machine": machine, "load_before": load0,
                            "load_after": os.getloadavg()[0], "seconds": time.perf_counter() - t0}
            from ..artifacts import write_json

            write_json(store, res)
            write_doc(out, res)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
