"""Dask sweep: scheduler address path, cache/resume after a kill, failure isolation."""

import json
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from solver.errors import KimaValueError
from solver.fe.sweep import atomic_write, code_version, probe_task, run_key, run_sweep


def _lines(path):
    p = Path(path)
    return p.read_text().split() if p.exists() else []


def test_in_process_failure_isolated_and_reported(tmp_path):
    counter = tmp_path / "calls.txt"
    cases = [{"x": float(x), "counter": str(counter), "fail": x == 2} for x in range(4)]
    res = run_sweep(probe_task, cases, tmp_path / "cache", n_workers=0, progress=False)
    assert [r["status"] for r in res.records] == ["ok", "ok", "failed", "ok"]
    bad = res.failed[0]
    assert bad["inputs"]["x"] == 2.0 and "probe failure requested" in bad["error"]
    assert [r["result"]["y"] if r["result"] else None for r in res.records] == [0.0, 1.0, None, 9.0]
    # the failed run is not cached: the next sweep tries it again, the others come from the cache
    again = run_sweep(probe_task, cases, tmp_path / "cache", n_workers=0, progress=False)
    assert [r["status"] for r in again.records] == ["cached", "cached", "failed", "cached"]
    assert _lines(counter).count("2.0") == 2 and _lines(counter).count("1.0") == 1
    res.write_table(tmp_path / "status.csv")
    text = (tmp_path / "status.csv").read_text()
    assert "failed" in text and "ValueError" in text


def test_key_depends_on_inputs_function_and_code_version():
    k = run_key(probe_task, {"x": 1.0})
    assert k == run_key(probe_task, {"x": 1.0})
    assert k != run_key(probe_task, {"x": 1.0, "delay": 0.0})
    assert k != run_key(probe_task, {"x": 1.0}, version=code_version() + "-other")
    assert k != run_key(run_sweep, {"x": 1.0})


def test_code_version_changes_recompute(tmp_path):
    counter = tmp_path / "calls.txt"
    cases = [{"x": 1.0, "counter": str(counter)}]
    run_sweep(probe_task, cases, tmp_path, n_workers=0, progress=False, version="a")
    run_sweep(probe_task, cases, tmp_path, n_workers=0, progress=False, version="a")
    assert len(_lines(counter)) == 1
    r = run_sweep(probe_task, cases, tmp_path, n_workers=0, progress=False, version="b")
    assert r.records[0]["status"] == "ok" and len(_lines(counter)) == 2


def test_scheduler_address_path(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp", host="127.0.0.1",
                                  scheduler_port=0, dashboard_address=None) as cluster:
        addr = cluster.scheduler_address
        assert addr.startswith("tcp://127.0.0.1:")
        cases = [{"x": float(x), "fail": x == 3} for x in range(6)]
        res = run_sweep(probe_task, cases, tmp_path, scheduler=addr, progress=False)
        assert res.counts == {"ok": 5, "cached": 0, "failed": 1}
        assert [r["result"]["y"] for r in res.records if r["result"]] == [0.0, 1.0, 4.0, 16.0, 25.0]
        again = run_sweep(probe_task, cases, tmp_path, scheduler=addr, progress=False)
        assert again.counts == {"ok": 0, "cached": 5, "failed": 1}


def test_unreachable_scheduler_is_one_clear_error(tmp_path):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    with pytest.raises(KimaValueError, match=r"scheduler: no Dask scheduler reachable at tcp://127.0.0.1"):
        run_sweep(probe_task, [{"x": 1.0}], tmp_path, scheduler=f"tcp://127.0.0.1:{port}", timeout=1.0,
                  progress=False)
    assert not any(tmp_path.rglob("*.json"))


_KILL_SCRIPT = textwrap.dedent("""
    import sys
    from solver.fe.sweep import probe_task, run_sweep
    cache, counter = sys.argv[1], sys.argv[2]
    cases = [{"x": float(x), "delay": 0.25, "counter": counter} for x in range(10)]
    run_sweep(probe_task, cases, cache, n_workers=1, processes=False, progress=False)
""")


def test_killed_sweep_resumes_without_recomputing(tmp_path):
    cache, counter = tmp_path / "cache", tmp_path / "calls.txt"
    proc = subprocess.Popen([sys.executable, "-c", _KILL_SCRIPT, str(cache), str(counter)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.time()
    try:
        while len(list(cache.rglob("*.json"))) < 3:
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.time() - t0 < 60.0
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    done = {json.loads(p.read_text())["inputs"]["x"] for p in cache.rglob("*.json")}
    assert 3 <= len(done) < 10  # killed mid-way
    calls_before = len(_lines(counter))
    cases = [{"x": float(x), "delay": 0.25, "counter": str(counter)} for x in range(10)]
    res = run_sweep(probe_task, cases, cache, n_workers=0, progress=False)
    new = [float(v) for v in _lines(counter)[calls_before:]]
    assert not set(new) & done  # nothing the cache had was computed again
    assert sorted(new) == sorted(set(range(10)) - done)  # and everything else exactly once
    assert {r["status"] for r in res.records if r["inputs"]["x"] in done} == {"cached"}
    assert [r["result"]["y"] for r in res.records] == [float(x) ** 2 for x in range(10)]
    n = len(_lines(counter))
    final = run_sweep(probe_task, cases, cache, n_workers=0, progress=False)
    assert len(_lines(counter)) == n and final.counts["cached"] == 10


def test_atomic_write_leaves_old_file_on_error(tmp_path):
    p = tmp_path / "a.txt"
    atomic_write(p, "old")

    with pytest.raises(TypeError):
        atomic_write(p, 12345)  # not bytes/str: fails before the rename
    assert p.read_text() == "old"
    assert [q.name for q in tmp_path.iterdir()] == ["a.txt"]


def test_local_workers_compile_numba_when_the_main_module_imported_it(tmp_path):
    """A local worker whose main module imported numba first (as the `kima` command does)
    compiles and runs numba code, and its FE engine defaults to one thread (the cap the
    cluster sets); with the thread count passed as NUMBA_NUM_THREADS every such run failed."""
    script = tmp_path / "main_with_numba.py"
    script.write_text(textwrap.dedent("""
        import numba                                  # imported before the cluster, as by `kima`
        from solver.fe.sweep import connect

        def task():
            from numba import njit
            from solver.fe.explicit import default_threads, thread_cap

            @njit
            def add_one(x):
                return x + 1

            return add_one(1), thread_cap(), default_threads(10 ** 7)

        if __name__ == "__main__":
            client, cluster = connect(None, n_workers=1)
            try:
                print(client.submit(task, pure=False).result())
            finally:
                client.close()
                cluster.close()
    """))
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=240,
                         cwd=str(Path(__file__).resolve().parents[1]))
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "(2, 1, 1)"


def test_thread_cap_reads_the_environment_and_names_a_bad_value(monkeypatch):
    from solver.fe.explicit import thread_cap

    monkeypatch.delenv("KIMA_FE_THREADS", raising=False)
    assert thread_cap() >= 1 << 20
    monkeypatch.setenv("KIMA_FE_THREADS", "3")
    assert thread_cap() == 3
    for bad in ("0", "-1", "two", "1.5"):
        monkeypatch.setenv("KIMA_FE_THREADS", bad)
        with pytest.raises(KimaValueError, match="KIMA_FE_THREADS"):
            thread_cap()
