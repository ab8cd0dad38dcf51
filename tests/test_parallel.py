"""run_map: serial, local processes and a Dask LocalCluster give the same results, in order."""

import ast
import dataclasses
import json
import logging
import os
import subprocess
import sys
import time
from pathlib import Path

import distributed
import numpy as np
import pytest

from nlosloc.bench.parallel import ClusterError, JobError, run_map
from nlosloc.errors import NlosError, SceneError
from nlosloc.sim.scene import load_scene
from nlosloc.sim.simulate import simulate

# processes and Dask clusters take seconds to start: the whole module is in the slow set
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def cluster():
    # two one-thread worker processes; no dashboard, so no port to bind and no log noise
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.ERROR,
    ) as c:
        yield c


@pytest.fixture(params=["serial", "processes", "dask"])
def backend(request):
    """run_map keyword arguments for each backend."""
    if request.param == "serial":
        return {}
    if request.param == "processes":
        return {"jobs": 2}
    return {"dask": request.getfixturevalue("cluster").scheduler_address}


@pytest.fixture(scope="module")
def scenes():
    base = load_scene("chamber:2")
    return [dataclasses.replace(base, seed=s) for s in range(4)]


@pytest.fixture(scope="module")
def serial(scenes):
    return run_map(simulate, scenes)


def assert_same_simulation(a, b):
    # bit for bit: the claim is "identical to the serial run", not "close"
    np.testing.assert_array_equal(a.session.audio, b.session.audio)
    np.testing.assert_array_equal(a.session.poses, b.session.poses)
    np.testing.assert_array_equal(a.true_poses, b.true_poses)
    assert len(a.session.scans) == len(b.session.scans)
    for x, y in zip(a.session.scans, b.session.scans, strict=True):
        np.testing.assert_array_equal(x.ranges, y.ranges)
        np.testing.assert_array_equal(x.detections, y.detections)


def finish_after_next(item):
    """Job 0 waits (at most 20 s) until job 1 has finished, so the two finish out of order."""
    i, folder = item
    if i == 0:
        deadline = time.monotonic() + 20.0
        while not (Path(folder) / "1.done").exists() and time.monotonic() < deadline:
            time.sleep(0.01)
    # the time is taken before the flag is raised, so job 0 (which waits for job 1's flag)
    # always reports a later time than job 1
    t = time.time()
    (Path(folder) / f"{i}.done").touch()
    return i, t


def test_seeds_give_different_sessions(serial):
    # otherwise the order checks below could not fail
    assert not np.array_equal(serial[0].session.audio, serial[1].session.audio)


def test_processes_identical_to_serial(scenes, serial):
    for a, b in zip(serial, run_map(simulate, scenes, jobs=2), strict=True):
        assert_same_simulation(a, b)


@pytest.mark.parametrize("how", ["address", "cluster", "client"])
def test_dask_identical_to_serial(cluster, scenes, serial, how):
    if how == "client":
        with distributed.Client(cluster, set_as_default=False) as client:
            got = run_map(simulate, scenes, dask=client)
            assert client.status == "running"  # a client that was passed in is left open
    else:
        target = cluster if how == "cluster" else cluster.scheduler_address
        got = run_map(simulate, scenes, dask=target)
    for a, b in zip(serial, got, strict=True):
        assert_same_simulation(a, b)


@pytest.mark.parametrize("parallel", ["processes", "dask"])
def test_order_kept_when_jobs_finish_out_of_order(tmp_path, cluster, parallel):
    kw = {"jobs": 2} if parallel == "processes" else {"dask": cluster.scheduler_address}
    got = run_map(finish_after_next, [(0, str(tmp_path)), (1, str(tmp_path))], **kw)
    assert [i for i, _ in got] == [0, 1]
    assert got[1][1] < got[0][1]  # job 1 did finish first


def test_progress_counts_every_job(backend):
    calls = []
    items = ["a", "bb", "ccc", "dddd", "eeeee"]
    got = run_map(str.upper, items, progress=lambda *args: calls.append(args), **backend)
    assert got == [s.upper() for s in items]
    assert calls == [(k, 5) for k in range(1, 6)]


def test_failing_job_is_named(backend):
    with pytest.raises(JobError, match=r"^job 1 \('nosuch'\) failed: ") as info:
        run_map(load_scene, ["los", "nosuch", "chamber"], **backend)
    assert isinstance(info.value.__cause__, SceneError)
    assert (info.value.index, info.value.item) == (1, "nosuch")


def test_empty_items_give_empty_list():
    assert run_map(str.upper, [], jobs=2) == []


@pytest.mark.parametrize("jobs", [0, -1, 1.5, "2", True, None])
def test_bad_jobs_rejected(jobs):
    with pytest.raises(ValueError, match=r"^jobs must be an integer >= 1, got "):
        run_map(str.upper, ["a"], jobs=jobs)


def test_jobs_and_dask_together_rejected():
    with pytest.raises(ValueError, match="either jobs"):
        run_map(str.upper, ["a"], jobs=2, dask="tcp://127.0.0.1:1")


def test_bad_dask_type_rejected():
    with pytest.raises(TypeError, match="got int"):
        run_map(str.upper, ["a"], dask=8786)


def test_unreachable_scheduler_is_a_cluster_error():
    t = time.perf_counter()
    with pytest.raises(ClusterError, match=r"no Dask scheduler answered at 'tcp://127\.0\.0\.1:1'"):
        run_map(str.upper, ["a"], dask="tcp://127.0.0.1:1", connect_timeout=1.0)
    assert time.perf_counter() - t < 5.0
    assert issubclass(ClusterError, RuntimeError)
    assert issubclass(ClusterError, NlosError)  # the CLI prints it on one line


def test_malformed_address_is_a_cluster_error():
    with pytest.raises(ClusterError, match=r"^'nohost' is not a Dask scheduler address: "):
        run_map(str.upper, ["a"], dask="nohost")


def test_missing_distributed_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # makes `import distributed` fail
    with pytest.raises(ImportError, match=r"pip install 'distributed>=2024'"):
        run_map(str.upper, ["a"], dask="tcp://127.0.0.1:1")


def test_workers_use_one_blas_thread(tmp_path):
    # __main__ imports numpy, so spawned workers load OpenBLAS (with the 2 threads the
    # environment asks for) before their initializer runs, as under the `nlosloc` script
    script = tmp_path / "blas_threads.py"
    script.write_text(
        "import os\n"
        "import numpy  # noqa: F401\n"
        "import threadpoolctl\n"
        "from nlosloc.bench.parallel import run_map\n\n"
        "def blas_threads(_):\n"
        "    info = threadpoolctl.threadpool_info()\n"
        "    return [p['num_threads'] for p in info], os.environ['OMP_NUM_THREADS']\n\n"
        "if __name__ == '__main__':\n"
        "    print(blas_threads(None))\n"
        "    print(run_map(blas_threads, range(2), jobs=2))\n"
    )
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "2", "OMP_NUM_THREADS": "2"}
    out = subprocess.run(
        [sys.executable, str(script)], env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    parent, workers = (ast.literal_eval(line) for line in out.stdout.strip().splitlines())
    assert parent[0]
    if set(parent[0]) == {1}:
        pytest.skip("OpenBLAS caps its threads at the cores, and this machine has one")
    assert set(parent[0]) == {2}  # the parent keeps its 2 threads
    assert workers == [([1] * len(parent[0]), "1")] * 2


def test_bench_cases_on_a_cluster_equal_the_serial_run(cluster):
    # the benchmark's own job: every figure but the times is identical on Dask
    from nlosloc.bench.suites import Case, run_case

    cases = [Case("los", "los", 0, (3.0, 0.5)), Case("chamber", "chamber:4", 1)]

    def strip(r):
        return {k: v for k, v in r.items() if k not in ("timing", "simulate_s")}

    serial = [strip(r) for r in run_map(run_case, cases)]
    remote = [strip(r) for r in run_map(run_case, cases, dask=cluster.scheduler_address)]
    # as JSON, so that NaN (no NLOS angle in view) compares equal to itself
    assert json.dumps(remote, sort_keys=True) == json.dumps(serial, sort_keys=True)
    assert len(serial[1]["events"]) == 4 * 3
