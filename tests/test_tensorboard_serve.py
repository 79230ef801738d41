"""`tensorboard --logdir DIR` serves a run: start it on 127.0.0.1, ask its HTTP API, stop it."""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from spcoae_torch.exploration.session import explore


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_tensorboard_serves_the_scalar_tags(tmp_path):
    explore(
        tmp_path / "run",
        dict(env="default:11", planner="ig-cost", particles=20, pseudo=2, steps=3),
        progress=False,
    )
    exe = shutil.which("tensorboard", path=str(Path(sys.executable).parent))
    assert exe, "tensorboard is a dependency and installs its command"
    port = free_port()
    server = subprocess.Popen(
        [exe, "--logdir", str(tmp_path), "--host", "127.0.0.1", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        tags: dict = {}
        for _ in range(120):  # up to about a minute to come up and load the event files
            try:
                url = f"http://127.0.0.1:{port}/data/plugin/scalars/tags"
                with urllib.request.urlopen(url, timeout=2) as reply:
                    tags = json.loads(reply.read())
                if any("metrics/ig_max" in run for run in tags.values()):
                    break
            except OSError:
                pass
            time.sleep(0.5)
        else:
            pytest.fail(f"tensorboard on 127.0.0.1 never listed the run's scalars: {tags}")
        run_tags = tags["run/tensorboard"]
        assert "metrics/ari_C_padded" in run_tags and "metrics/ig_max" in run_tags
    finally:
        server.terminate()
        server.wait(timeout=30)
