"""A real Ray cluster on this machine: a head node and a worker node, each its own raylet.

The worker node is killed mid-grid; the grid must still complete, every run equal to the same run
made without interruption. The cluster is stopped at the end, whatever happens.

Ray binds a node started with ``ray start`` to the machine's outward address, and refuses a
second ``ray start`` node in its loopback-only mode (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``), so
the test starts both nodes with Ray's own ``ray.cluster_utils.Cluster``: the same node processes
(GCS, raylets, object stores) as ``ray start``, all bound to 127.0.0.1.
"""

from __future__ import annotations

import os
import secrets
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from safecl.grid.specs import study_specs
from safecl.runfolder import run_status
from safecl.training.train import train

pytestmark = pytest.mark.slow
ray = pytest.importorskip("ray", reason="the Ray extra is not installed (make test installs it)")

LOOPBACK_ONLY = {"RAY_USAGE_STATS_ENABLED": "0", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
                 "RAY_AUTH_MODE": "token"}


def deterministic_part(folder: Path) -> pd.DataFrame:
    df = pd.read_csv(folder / "progress.csv")
    return df[[c for c in df.columns if not c.startswith("Time/")]]


@pytest.fixture
def cluster(monkeypatch):
    """A token-authenticated two-node cluster on loopback; yields (address, worker node, env)."""
    from ray.cluster_utils import Cluster

    for key, value in {**LOOPBACK_ONLY, "RAY_AUTH_TOKEN": secrets.token_hex(16)}.items():
        monkeypatch.setenv(key, value)
    cluster = Cluster(initialize_head=True, head_node_args={
        "num_cpus": 1, "node_ip_address": "127.0.0.1", "include_dashboard": False})
    try:
        worker = cluster.add_node(num_cpus=1, node_ip_address="127.0.0.1")
        yield cluster, worker, dict(os.environ)
    finally:
        cluster.shutdown()


def test_grid_survives_the_death_of_a_worker_node(cluster, tmp_path):
    ray_cluster, worker, env = cluster
    results = tmp_path / "results"
    specs = study_specs("smoke", robots=("halfcheetah",), algos=("ppo-ewc", "ppo-lag"),
                        tasks=("nominal", "back", "nominal", "back"))
    # a driver process of its own, as `safecl grid --backend ray` would be; four-task smoke specs
    # (the CLI has no per-field overrides) so the runs are still going when the node dies
    driver = subprocess.Popen(
        [sys.executable, "-c",
         "import sys; from safecl.grid.backends import run_grid; "
         "from safecl.grid.specs import study_specs; "
         "specs = study_specs('smoke', robots=('halfcheetah',), algos=('ppo-ewc', 'ppo-lag'), "
         "tasks=('nominal', 'back', 'nominal', 'back')); "
         f"out = run_grid(specs, {str(results)!r}, backend='ray', address={ray_cluster.address!r}, report_every=2); "
         "print([o.state for o in out]); sys.exit(0 if all(o.state == 'finished' for o in out) else 1)"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    deadline = time.time() + 240
    while time.time() < deadline:
        if all(run_status(s.folder(results)).get("epoch", 0) > 0 for s in specs):
            break  # both runs are under way, one on each node
        if driver.poll() is not None:
            break
        time.sleep(0.2)
    assert driver.poll() is None, "the grid must still be running when the node dies"
    ray_cluster.remove_node(worker, allow_graceful=False)  # SIGKILL to the node's processes
    out, _ = driver.communicate(timeout=600)
    assert driver.returncode == 0, out[-3000:]
    assert "['finished', 'finished']" in out
    for spec in specs:
        train(spec.config, tmp_path / "reference" / spec.name, progress_bar=False)
        pd.testing.assert_frame_equal(deterministic_part(spec.folder(results)),
                                      deterministic_part(tmp_path / "reference" / spec.name))
