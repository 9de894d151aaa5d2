"""The Ray backend on a running cluster: RAY_ADDRESS alone connects, the CPUs set the workers.

One test runs ``reproduce --quick`` on a real two-node cluster: a head and a second node
started as separate ``ray start`` processes on 127.0.0.1. The others stand in a fake
``ray`` module, to see what the backend asks of Ray.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import types
from collections.abc import Iterator
from pathlib import Path
from secrets import token_hex
from typing import Any

import pytest

from tips_gym.study import reproduce as rp

ROOT = Path(__file__).resolve().parents[2]


class FakeRay(types.ModuleType):
    """What the backend asks of Ray: ``init``'s arguments; a cluster of ``cpus`` CPUs."""

    def __init__(self, cpus: float = 6, fail: bool = False) -> None:
        super().__init__("ray")
        self.cpus, self.fail = cpus, fail
        self.inits: list[dict[str, Any]] = []
        self.shut = 0

    def init(self, **kwargs: Any) -> None:
        self.inits.append(kwargs)
        if self.fail:
            raise ConnectionError("could not reach the cluster")

    def cluster_resources(self) -> dict[str, float]:
        return {"CPU": self.cpus}

    def shutdown(self) -> None:
        self.shut += 1


def _counting_runner(seen: list[int]) -> Any:
    def run(pending: list[rp.Job], out: Path, workers: int, finished: Any, **_: Any) -> None:
        seen.append(workers)
        for job in pending:
            finished(rp._crashed(out, job, "not run"))

    return run


def test_ray_address_in_the_environment_joins_that_cluster_with_its_cpus(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fake, seen = FakeRay(cpus=6), []
    monkeypatch.setitem(sys.modules, "ray", fake)
    monkeypatch.setattr(rp, "_run_ray", _counting_runner(seen))
    monkeypatch.setenv("RAY_ADDRESS", "10.0.0.1:6379")
    job = rp.Job("dcoach", "CartPole-v1", 0)
    rp.reproduce([job], tmp_path / "a", backend="ray", progress=False, check=False)
    rp.reproduce([job], tmp_path / "b", workers=2, backend="ray", progress=False, check=False)
    assert [i.get("address") for i in fake.inits] == ["10.0.0.1:6379"] * 2
    assert not any("num_cpus" in i for i in fake.inits)  # Ray refuses it on a cluster
    assert seen == [6, 2] and fake.shut == 2
    sessions = json.loads((tmp_path / "a" / "study.json").read_text())["sessions"]
    assert sessions[0]["workers"] == 6 and sessions[0]["ray_nodes"] == 0
    monkeypatch.delenv("RAY_ADDRESS")
    rp.reproduce([job], tmp_path / "c", backend="ray", progress=False, check=False)
    assert fake.inits[-1]["num_cpus"] == 1 and "address" not in fake.inits[-1] and seen[-1] == 1


def test_a_cluster_that_cannot_be_reached_leaves_no_study_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "ray", FakeRay(fail=True))
    monkeypatch.setenv("RAY_ADDRESS", "10.0.0.1:6379")
    with pytest.raises(ConnectionError):
        rp.reproduce([rp.Job("dcoach", "CartPole-v1", 0)], tmp_path / "s", backend="ray")
    assert not (tmp_path / "s").exists()


# ----------------------------------------------------------------------------- a real cluster


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _ray_start(args: list[str], log: Path, env: dict[str, str]) -> subprocess.Popen[bytes]:
    """``ray start --block ...`` in a session of its own (its daemons end with it)."""
    ray = shutil.which("ray", path=str(Path(sys.executable).parent)) or "ray"
    with log.open("wb") as handle:
        return subprocess.Popen(
            [ray, "start", "--block", "--disable-usage-stats", "--num-cpus=1",
             "--node-ip-address=127.0.0.1", "--object-store-memory=100000000", *args],
            stdout=handle, stderr=subprocess.STDOUT, env=env, start_new_session=True,
        )  # fmt: skip


def _wait_started(process: subprocess.Popen[bytes], log: Path, timeout: float = 180) -> None:
    deadline = time.monotonic() + timeout
    while "Ray runtime started" not in log.read_text(errors="replace"):
        if process.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError(f"ray start did not start:\n{log.read_text(errors='replace')}")
        time.sleep(0.2)


def _stop(processes: list[subprocess.Popen[bytes]]) -> None:
    """End the ``ray start`` sessions this test began: SIGTERM, then SIGKILL after 5 s."""
    for process in processes:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGTERM)
    deadline = time.monotonic() + 5
    for process in processes:
        try:
            process.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
        try:
            os.killpg(process.pid, signal.SIGKILL)  # daemons left in its session
        except ProcessLookupError:
            pass
        process.wait()


@pytest.fixture
def two_node_cluster() -> Iterator[dict[str, str]]:
    """A head and a second node, one CPU each, as separate processes.

    Yields what a client needs in its environment: ``RAY_ADDRESS`` and the cluster's
    token. Ray 2.61 starts every cluster with token authentication, and ``ray start``
    refuses to start without a token (there is none in a fresh home folder); the cluster
    gets its own (``RAY_AUTH_TOKEN``), which older Rays, without authentication, ignore.
    """
    pytest.importorskip("ray")
    temp = Path(tempfile.mkdtemp(prefix="tips-ray-"))  # short: Ray's socket paths are limited
    address = f"127.0.0.1:{_free_port()}"
    client = {"RAY_ADDRESS": address, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": token_hex(32)}
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", **client}
    env.pop("RAY_ADDRESS")
    started: list[subprocess.Popen[bytes]] = []
    try:
        head = _ray_start(
            ["--head", f"--port={address.split(':')[1]}", "--include-dashboard=false",
             f"--temp-dir={temp / 'ray'}"], temp / "head.log", env,
        )  # fmt: skip
        started.append(head)
        _wait_started(head, temp / "head.log")
        node = _ray_start([f"--address={address}"], temp / "node.log", env)
        started.append(node)
        _wait_started(node, temp / "node.log")
        yield client
    finally:
        _stop(started)
        shutil.rmtree(temp, ignore_errors=True)


def test_reproduce_quick_runs_on_both_nodes_of_a_cluster_named_by_ray_address(
    two_node_cluster: dict[str, str], tmp_path: Path
) -> None:
    env = {
        **os.environ, **two_node_cluster, "MPLBACKEND": "Agg",
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }  # fmt: skip
    out = tmp_path / "study"
    argv = ["reproduce", "--quick", "--envs", "CartPole-v1", "--methods", "dcoach", "teleop-action",
            "--backend", "ray", "--out", str(out), "--quiet"]  # fmt: skip
    done = subprocess.run(
        [sys.executable, "-m", "tips_gym", *argv], env=env, capture_output=True, text=True,
        timeout=400,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    session = json.loads((out / "study.json").read_text())["sessions"][-1]
    assert (session["backend"], session["workers"], session["jobs_run"]) == ("ray", 2, 2)
    assert session["ray_nodes"] == 2  # one CPU a node: the two jobs ran side by side
    for result in (out / "jobs").rglob("result.json"):
        assert json.loads(result.read_text())["status"] == "ok", result
