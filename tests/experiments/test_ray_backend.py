"""The sweeps' backends: a real local Ray instance (loopback only) against the local ones.

A tiny grid of Experiment I (``default:11``, ``ig-cost`` and ``random``, two trials, R = 20,
J = 2, four steps) runs in this process as the reference; on Ray, on a pool of local worker
processes, with a worker killed mid-run (its task kills its own process at its second step on
its first try), and stopped by SIGINT then resumed, it gives the same runs bit for bit in
float64 (``steps.csv`` without the ``seconds_*`` columns, and every tensor and number of the
checkpoints). A run that fails twice is listed in ``failures.csv`` and the sweep raises.

The Ray tests skip where Ray is not installed (``pip install -e '.[ray]'``; CI installs it);
the local ones and the message that says how to install Ray always run.
"""

from __future__ import annotations

import csv
import functools
import glob
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from spcoae_torch.cli import main
from spcoae_torch.errors import UserError
from spcoae_torch.experiments.exp1 import plan_exp1
from spcoae_torch.experiments.homes import resolve_homes
from spcoae_torch.experiments.methods import parse_methods
from spcoae_torch.experiments.runner import FAILURE_COLUMNS, SweepFailed, execute, run_all

HOME = "home=default:11"
METHODS = "ig-cost,random"
SIZES = dict(trials=2, particles=20, pseudo=2, steps=4)
ARGS = ["--homes", HOME, "--methods", METHODS, "--trials", "2", "--particles", "20"]
ARGS += ["--pseudo", "2", "--steps", "4", "--no-pictures"]
NAMES = ["ig-cost/trial0", "ig-cost/trial1", "random/trial0", "random/trial1"]
NO_RAY = "Ray is not installed (pip install -e '.[ray]'); CI installs it"
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "RAY_USAGE_STATS_ENABLED": "0"}
HANG_GUARD = 900  # seconds: a subprocess still running then is hung, not slow


def plan(out):
    return plan_exp1(out, resolve_homes(HOME), parse_methods(METHODS), **SIZES)


def name_of(folder) -> str:
    folder = Path(folder)
    return f"{folder.parent.name}/{folder.name}"


def faulty(flags, folder, config, state, tick=None, *, kill=(), once=(), fail=()):
    """:func:`execute`, with faults by run name (``ig-cost/trial0``): on its first try a run
    in ``kill`` kills its own process at its second step (logged, not yet checkpointed), and
    one in ``once`` raises at its first step (logged, not yet checkpointed); a run in ``fail``
    raises on every try. ``flags`` is a folder that remembers the first tries."""
    name = name_of(folder)
    if name in fail:
        raise RuntimeError(f"broken on purpose: {name}")
    flag = Path(flags) / name.replace("/", "-")
    first = name in (*kill, *once) and not flag.exists()
    if not first:
        return execute(folder, config, state, tick=tick)
    flag.write_text(str(os.getpid()))
    steps = 0

    def tick_then_fault():
        nonlocal steps
        if tick is not None:
            tick()
        steps += 1
        if name in once:
            raise OSError(f"lost the disk for a moment: {name}")
        if steps == 2:
            os.kill(os.getpid(), signal.SIGKILL)

    return execute(folder, config, state, tick=tick_then_fault)


def canonical(value, path=""):
    """Every number and tensor of a checkpoint as exact text, ``seconds*`` keys left out."""
    if isinstance(value, dict):
        out = {}
        for key, item in value.items():
            if not str(key).startswith("seconds"):
                out[key] = canonical(item, f"{path}/{key}")
        return out
    if isinstance(value, list | tuple):
        return [canonical(item, f"{path}[{i}]") for i, item in enumerate(value)]
    if isinstance(value, torch.Tensor):
        tensor = value.detach().cpu().contiguous()
        return (str(tensor.dtype), tuple(tensor.shape), tensor.numpy().tobytes().hex())
    if isinstance(value, float):
        return value.hex()
    return value


def fingerprint(out, names=NAMES) -> dict[str, tuple]:
    """Per run: its steps.csv rows without seconds_* and its checkpoint, exactly."""
    prints = {}
    for run in plan(out):
        if name_of(run.folder) not in names:
            continue
        with open(run.folder / "steps.csv", newline="", encoding="utf-8") as handle:
            rows = [
                {k: v for k, v in row.items() if not k.startswith("seconds_")}
                for row in csv.DictReader(handle)
            ]
        assert len(rows) == SIZES["steps"], run.folder
        checkpoint = torch.load(run.folder / "checkpoint.pt", weights_only=True)
        prints[name_of(run.folder)] = (rows, canonical(checkpoint))
    return prints


def failures_of(out) -> dict[str, dict[str, str]]:
    with open(Path(out) / "failures.csv", newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    assert rows and list(rows[0]) == FAILURE_COLUMNS
    return {name_of(r["folder"]): r for r in rows}


def cli(out, *extra):
    return [sys.executable, "-m", "spcoae_torch.cli", "exp1", *ARGS, "--out", str(out), *extra]


def sigint_default():
    # A shell's background job starts with SIGINT ignored, and a child inherits that; the sweep
    # under test must see Ctrl-C as a person's terminal sends it.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The grid in this process, one run after another: what every backend must give."""
    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("reference")
    run_all(plan(out), progress=False)
    prints = fingerprint(out)
    assert torch.load(plan(out)[0].folder / "checkpoint.pt", weights_only=True)["explorer"][
        "filter"
    ]["tensors"]["log_weights"].dtype == (torch.float64)
    return prints


@pytest.fixture(scope="module")
def ray_instance():
    """A real local Ray instance of two CPUs on this machine (no dashboard, loopback only)."""
    ray = pytest.importorskip("ray", reason=NO_RAY)
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    # The tasks below run this module's helpers: send them by value, as a script's would be.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield ray
    ray.shutdown()


# -- without Ray ---------------------------------------------------------------------------------


def test_without_ray_the_backend_says_how_to_install_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray fails, as without the extra
    assert main(["exp1", *ARGS, "--out", str(tmp_path / "x"), "--backend", "ray"]) == 2
    assert "pip install -e '.[ray]'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()  # refused before anything was written
    for command in (["prelim", "--home", "default:11"], ["exp2"]):
        assert main([*command, "--out", str(tmp_path / "y"), "--backend", "ray"]) == 2
        assert "pip install -e '.[ray]'" in capsys.readouterr().err


def test_ray_options_are_refused_on_the_local_backend(tmp_path, capsys):
    out = str(tmp_path / "x")
    assert main(["exp1", *ARGS, "--out", out, "--address", "auto"]) == 2
    assert "needs --backend ray" in capsys.readouterr().err
    assert main(["exp1", *ARGS, "--out", out, "--gpus-per-run", "0.5"]) == 2
    assert "needs --backend ray" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # argparse's own refusal
        main(["exp1", *ARGS, "--out", out, "--backend", "slurm"])
    assert not Path(out).exists()


def test_in_process_a_failed_run_is_tried_again_and_one_failing_twice_is_listed(
    tmp_path, reference
):
    out = tmp_path / "sweep"
    task = functools.partial(
        faulty, str(tmp_path), once=("random/trial0",), fail=("ig-cost/trial1",)
    )
    with pytest.raises(SweepFailed, match="1 run\\(s\\) of 4 failed twice") as caught:
        run_all(plan(out), progress=False, task=task, failures=out / "failures.csv")
    assert "broken on purpose: ig-cost/trial1" in str(caught.value)
    rows = failures_of(out)
    assert set(rows) == {"random/trial0", "ig-cost/trial1"}
    assert rows["random/trial0"]["outcome"] == "recovered"
    assert rows["random/trial0"]["attempts"] == "2"
    assert rows["random/trial0"]["first_error"].startswith("OSError: lost the disk")
    assert rows["ig-cost/trial1"]["outcome"] == "failed"
    assert rows["ig-cost/trial1"]["attempts"] == "2"
    assert rows["ig-cost/trial1"]["error"] == "RuntimeError: broken on purpose: ig-cost/trial1"
    done = sorted(name_of(r.folder) for r in plan(out) if (r.folder / "summary.json").exists())
    assert done == ["ig-cost/trial0", "random/trial0", "random/trial1"]
    # The run that failed at its first step resumed from it: the same run as uninterrupted.
    assert fingerprint(out, done) == {name: reference[name] for name in done}
    # The same sweep without the fault: the failed run alone runs, and failures.csv goes.
    run_all(plan(out), progress=False, failures=out / "failures.csv")
    assert not (out / "failures.csv").exists()
    assert fingerprint(out) == reference


def test_a_killed_local_worker_process_fails_its_run_only_and_the_retry_resumes_it(
    tmp_path, reference
):
    out = tmp_path / "sweep"
    task = functools.partial(faulty, str(tmp_path), kill=("ig-cost/trial0",))
    run_all(plan(out), workers=2, progress=False, task=task, failures=out / "failures.csv")
    rows = failures_of(out)
    assert list(rows) == ["ig-cost/trial0"]
    assert rows["ig-cost/trial0"]["outcome"] == "recovered"
    assert "died (killed by signal 9)" in rows["ig-cost/trial0"]["first_error"]
    assert (tmp_path / "ig-cost-trial0").exists()  # the first try did run, and die
    assert fingerprint(out) == reference


# -- on Ray ----------------------------------------------------------------------------------------
# The subprocess test comes first: it starts its own private Ray instance, before this module's
# instance (the ray_instance fixture) is up, so that two never share the two cores.


def test_a_sweep_stopped_on_ray_resumes_only_the_runs_not_finished(tmp_path, reference):
    pytest.importorskip("ray", reason=NO_RAY)
    out = tmp_path / "sweep"
    command = cli(out, "--backend", "ray", "--workers", "1")
    log = tmp_path / "first.log"
    with open(log, "w") as handle:
        first = subprocess.Popen(
            command, stdout=handle, stderr=subprocess.STDOUT, env=ENV, preexec_fn=sigint_default
        )
        started = time.monotonic()
        while not glob.glob(str(out / "runs/*/*/*/summary.json")):
            assert first.poll() is None, log.read_text()
            assert time.monotonic() - started < HANG_GUARD, "no run finished"
            time.sleep(0.05)
        first.send_signal(signal.SIGINT)  # Ctrl-C after the first run
        assert first.wait(HANG_GUARD) == 130, log.read_text()
    assert "the same command resumes the others" in log.read_text()
    finished = {
        name_of(r.folder): os.stat(r.folder / "summary.json").st_mtime_ns
        for r in plan(out)
        if (r.folder / "summary.json").exists()
    }
    assert 1 <= len(finished) < len(NAMES), "the sweep ended before it was stopped"
    second = subprocess.run(
        command, capture_output=True, text=True, env=ENV, timeout=HANG_GUARD, check=False
    )
    assert second.returncode == 0, second.stderr
    assert f"{len(NAMES) - len(finished)} run(s) of {len(NAMES)}" in second.stderr
    for run in plan(out):
        if name_of(run.folder) in finished:  # not run again
            assert os.stat(run.folder / "summary.json").st_mtime_ns == finished[name_of(run.folder)]
    assert "4 runs aggregated" in second.stdout
    assert not (out / "failures.csv").exists()
    assert fingerprint(out) == reference


def test_ray_gives_the_same_runs_as_this_process_bit_for_bit(tmp_path, reference, ray_instance):
    out = tmp_path / "sweep"
    summaries = run_all(plan(out), backend="ray", progress=False, failures=out / "failures.csv")
    assert len(summaries) == 4 and all(s["steps"] == 4 for s in summaries.values())
    assert not (out / "failures.csv").exists()
    assert fingerprint(out) == reference


def test_a_killed_ray_worker_is_retried_and_a_run_failing_twice_is_reported(
    tmp_path, reference, ray_instance
):
    out = tmp_path / "sweep"
    task = functools.partial(
        faulty, str(tmp_path), kill=("random/trial1",), fail=("ig-cost/trial0",)
    )
    with pytest.raises(SweepFailed) as caught:
        run_all(plan(out), backend="ray", progress=False, task=task, failures=out / "failures.csv")
    rows = failures_of(out)
    assert rows["random/trial1"]["outcome"] == "recovered"
    assert rows["random/trial1"]["attempts"] == "2"
    assert "WorkerCrashedError" in rows["random/trial1"]["first_error"]
    assert rows["ig-cost/trial0"]["outcome"] == "failed"
    assert rows["ig-cost/trial0"]["attempts"] == "2"
    assert rows["ig-cost/trial0"]["error"] == "RuntimeError: broken on purpose: ig-cost/trial0"
    assert [r["run"] for r in caught.value.failures if r["outcome"] == "failed"] == [
        "default-11/ig-cost/trial0"
    ]
    assert "default-11/ig-cost/trial0" in str(caught.value)
    others = ("ig-cost/trial1", "random/trial0", "random/trial1")
    assert fingerprint(out, others) == {name: reference[name] for name in others}
    assert not (plan(out)[0].folder / "summary.json").exists()
    # The same sweep again, without the fault: the failed run alone, and then all as reference.
    run_all(plan(out), backend="ray", progress=False, failures=out / "failures.csv")
    assert not (out / "failures.csv").exists()
    assert fingerprint(out) == reference


def test_experiment_two_runs_as_one_ray_task(tmp_path, ray_instance):
    from spcoae_torch.experiments.exp2 import run_experiment2

    options = dict(home="flat6", steps=3, particles=10, pseudo=2, tensorboard=False)
    options["snapshots"] = (2,)
    result = run_experiment2(tmp_path / "ray", backend="ray", progress=False, **options)
    local = run_experiment2(tmp_path / "local", progress=False, **options)
    assert result["steps"] == local["steps"] == 3
    assert result["ari_C_padded"] == local["ari_C_padded"]
    assert (tmp_path / "ray" / "learning.png").is_file()
    with pytest.raises(UserError, match="holds another run"):  # not retried: not resumable
        run_experiment2(tmp_path / "ray", backend="ray", progress=False, **options)
