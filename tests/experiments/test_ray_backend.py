"""A real Ray cluster on this machine: a head node and a worker node started with `ray start`.

The worker node is killed mid-grid; the grid must still complete, every run equal to the same run
made without interruption. The cluster is stopped at the end, whatever happens.
"""

from __future__ import annotations

import os
import secrets
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from safecl.experiments.grid import study_specs
from safecl.train import run_status, train

pytestmark = pytest.mark.slow
ray = pytest.importorskip("ray", reason="the Ray extra is not installed (make test installs it)")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def deterministic_part(folder: Path) -> pd.DataFrame:
    df = pd.read_csv(folder / "progress.csv")
    return df[[c for c in df.columns if not c.startswith("Time/")]]


def ray_environment() -> dict:
    """A token-authenticated cluster bound to the loopback address only.

    Ray replaces 127.0.0.1 by the machine's outward address unless multi-node clustering is
    switched to its local mode (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``); every process of the test
    (both nodes and the driver) gets the same fresh token.
    """
    return {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
            "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(16)}


@pytest.fixture
def cluster(tmp_path):
    ray_cli = str(Path(sys.executable).with_name("ray"))
    port = free_port()
    env = ray_environment()
    common = ["--num-cpus=1", "--disable-usage-stats"]
    subprocess.run([ray_cli, "start", "--head", f"--port={port}", "--node-ip-address=127.0.0.1",
                    "--include-dashboard=false", *common], check=True, env=env,
                   capture_output=True, timeout=120)
    worker = subprocess.Popen(
        [ray_cli, "start", f"--address=127.0.0.1:{port}", "--node-ip-address=127.0.0.1", "--block",
         *common], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True)
    try:
        yield f"127.0.0.1:{port}", worker, env
    finally:
        if worker.poll() is None:
            os.killpg(worker.pid, signal.SIGKILL)
        subprocess.run([ray_cli, "stop", "--force"], env=env, capture_output=True, timeout=120)


def test_grid_survives_the_death_of_a_worker_node(cluster, tmp_path):
    address, worker, env = cluster
    results = tmp_path / "results"
    specs = study_specs("smoke", robots=("halfcheetah",), algos=("ppo-ewc", "ppo-lag"),
                        tasks=("nominal", "back", "nominal", "back"))
    # a driver process of its own, as `safecl grid --backend ray` would be; four-task smoke specs
    # (the CLI has no per-field overrides) so the runs are still going when the node dies
    driver = subprocess.Popen(
        [sys.executable, "-c",
         "import sys; from safecl.experiments.backends import run_grid; "
         "from safecl.experiments.grid import study_specs; "
         "specs = study_specs('smoke', robots=('halfcheetah',), algos=('ppo-ewc', 'ppo-lag'), "
         "tasks=('nominal', 'back', 'nominal', 'back')); "
         f"out = run_grid(specs, {str(results)!r}, backend='ray', address={address!r}, report_every=2); "
         "print([o.state for o in out]); sys.exit(0 if all(o.state == 'finished' for o in out) else 1)"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    deadline = time.time() + 240
    while time.time() < deadline:
        if sum(run_status(s.folder(results)).get("epoch", 0) > 0 for s in specs) >= 2:
            break
        if driver.poll() is not None:
            break
        time.sleep(0.2)
    assert worker.poll() is None, "the worker node must still be up when it is killed"
    assert driver.poll() is None, "the grid must still be running when the node dies"
    os.killpg(worker.pid, signal.SIGKILL)  # the worker node dies with its running task
    out, _ = driver.communicate(timeout=600)
    assert driver.returncode == 0, out[-3000:]
    for spec in specs:
        train(spec.config, tmp_path / "reference" / spec.name, progress_bar=False)
        pd.testing.assert_frame_equal(deterministic_part(spec.folder(results)),
                                      deterministic_part(tmp_path / "reference" / spec.name))
