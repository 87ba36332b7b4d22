"""The task runner: parallel, results kept as they finish, failures recorded, resume, Dask."""

import json
import os

import pytest

from studies.runner import RunnerError, run_tasks


def square(task):
    if task.get("fail"):
        raise ValueError(f"bad seed {task['x']}")
    return {"y": task["x"] ** 2}


def test_local_pool_results_in_task_order(tmp_path):
    tasks = [{"key": f"r{i}", "x": i} for i in range(6)]
    recs = run_tasks(square, tasks, tmp_path, workers=2, progress=False)
    assert [r["result"]["y"] for r in recs] == [i * i for i in range(6)]
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == sorted(f"r{i}.json" for i in range(6))


def test_failure_is_recorded_with_its_task_and_others_survive(tmp_path):
    tasks = [{"key": "a", "x": 1}, {"key": "b", "x": 2, "fail": True}, {"key": "c", "x": 3}]
    recs = run_tasks(square, tasks, tmp_path, workers=1, progress=False)
    assert [r["ok"] for r in recs] == [True, False, True]
    assert "ValueError: bad seed 2" in recs[1]["error"] and recs[1]["task"]["x"] == 2


def test_resume_skips_finished_runs(tmp_path):
    tasks = [{"key": "a", "x": 1}, {"key": "b", "x": 2}]
    run_tasks(square, tasks, tmp_path, workers=1, progress=False)
    rec = json.loads((tmp_path / "runs" / "a.json").read_text())
    rec["result"]["y"] = -99  # a finished run is not recomputed
    (tmp_path / "runs" / "a.json").write_text(json.dumps(rec))
    recs = run_tasks(square, tasks + [{"key": "c", "x": 3}], tmp_path, workers=1, progress=False)
    assert [r["result"]["y"] for r in recs] == [-99, 4, 9]


def test_bad_keys():
    with pytest.raises(RunnerError, match="unique"):
        run_tasks(square, [{"key": "a", "x": 1}, {"key": "a", "x": 2}], progress=False)
    with pytest.raises(RunnerError, match="cannot name"):
        run_tasks(square, [{"key": "../x", "x": 1}], progress=False)


def test_dask_local_cluster(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        recs = run_tasks(square, [{"key": f"k{i}", "x": i} for i in range(4)], tmp_path,
                         scheduler=client, progress=False)
    assert [r["result"]["y"] for r in recs] == [0, 1, 4, 9]


def sleeper(task):
    import os
    import time

    with open(os.path.join(task["dir"], f"{task['key']}.pid"), "w") as f:
        f.write(str(os.getpid()))
    time.sleep(120)
    return {}


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as f:
            return "\nState:\tZ" not in f.read()
    except FileNotFoundError:
        return False


def test_sigterm_stops_the_local_workers_too(tmp_path):
    """A run killed with SIGTERM (not only Ctrl-C) takes its worker processes with it."""
    import os
    import signal
    import subprocess
    import sys
    import time

    code = ("import sys; from studies.runner import run_tasks; from tests.test_studies_runner import sleeper; "
            f"run_tasks(sleeper, [{{'key': k, 'dir': {str(tmp_path)!r}}} for k in 'ab'], None, workers=2, "
            "progress=False)")
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=os.getcwd())
    pids = []
    deadline = time.time() + 60
    while time.time() < deadline and len(pids) < 2:
        pids = [int(p.read_text()) for p in tmp_path.glob("*.pid") if p.read_text()]
        time.sleep(0.2)
    assert len(pids) == 2, "the workers did not start"
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) != 0
    deadline = time.time() + 10
    while time.time() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.2)
    assert not any(_alive(p) for p in pids)


_WARMED = 0  # how often warm_mark ran in this process


def warm_mark():
    global _WARMED
    _WARMED += 1


def pid_and_warm(task):
    import os

    return {"pid": os.getpid(), "warmed": _WARMED}


def test_keep_workers_keeps_warm_processes_across_calls(tmp_path):
    """Inside keep_workers, the calls of a study's phases run on one pool whose processes each
    ran the warm function once, before their first task; outside, each call starts cold."""
    from studies.runner import keep_workers

    tasks = lambda p: [{"key": f"{p}{i}", "x": i} for i in range(6)]  # noqa: E731
    with keep_workers(warm_mark):
        first = run_tasks(pid_and_warm, tasks("a"), tmp_path / "1", workers=2, progress=False)
        second = run_tasks(pid_and_warm, tasks("b"), tmp_path / "2", workers=2, progress=False)
    pids = {r["result"]["pid"] for r in first + second}
    assert len(pids) <= 2 and os.getpid() not in pids
    assert {r["result"]["pid"] for r in second} <= {r["result"]["pid"] for r in first}
    assert {r["result"]["warmed"] for r in first + second} == {1}
    cold = run_tasks(pid_and_warm, tasks("c"), tmp_path / "3", workers=2, progress=False)
    assert {r["result"]["warmed"] for r in cold} == {0}
    assert not {r["result"]["pid"] for r in cold} & pids  # that pool was shut down with the block


def test_keep_workers_warms_dask_workers(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    from studies.runner import keep_workers

    global _WARMED
    _WARMED = 0
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        with keep_workers(warm_mark):
            recs = run_tasks(pid_and_warm, [{"key": f"k{i}", "x": i} for i in range(4)], tmp_path,
                             scheduler=client, progress=False)
    # in-process workers share this module: the plugin ran once per worker, before the tasks
    assert {r["result"]["warmed"] for r in recs} == {2}
