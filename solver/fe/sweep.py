"""Sweeps of independent runs on Dask, cached on disk under a content hash.

One task per run. Each run is identified by the SHA-256 of everything that
determines its result: the task function (qualified name and source), its
inputs (canonical JSON: the FE soil file's content, the mesh sizes, the plate,
the speed, ...) and the code version (``solver._version`` plus a hash of the FE
engine's source files, :func:`code_version`). A finished run is written
atomically to ``<cache>/<key[:2]>/<key>.json`` by the client as soon as it
arrives, so a sweep that is interrupted (Ctrl-C, a killed job, a lost node)
resumes where it stopped and recomputes nothing it has. A run that raises is
reported with its inputs and traceback (status ``failed``) and does not stop the
others; failed runs are not cached and are tried again by the next sweep.

Where the runs go:

- ``scheduler=None``: a :class:`distributed.LocalCluster` sized to this machine
  (one single-threaded worker process per usable core, :func:`local_workers`);
- ``scheduler="tcp://host:8786"``: an existing scheduler (a cluster started with
  ``dask scheduler`` / ``dask worker``, dask-jobqueue or ``SSHCluster``; see
  ``docs/fe_calibration.md``);
- ``client=``: an existing :class:`distributed.Client`;
- ``n_workers=0``: in this process, one run after the other (no Dask).

The cache lives on the client's file system only; workers need no shared disk.
A task function must be importable on the workers (a function of the
``solver`` package, or one defined in ``__main__``, which Dask pickles by value).

>>> import tempfile
>>> with tempfile.TemporaryDirectory() as d:
...     res = run_sweep(probe_task, [{"x": 2.0}, {"x": 3.0}], d, n_workers=0, progress=False)
...     again = run_sweep(probe_task, [{"x": 2.0}, {"x": 3.0}], d, n_workers=0, progress=False)
>>> [r["result"]["y"] for r in res.records]
[4.0, 9.0]
>>> [r["status"] for r in again.records]
['cached', 'cached']
"""

import hashlib
import inspect
import json
import math
import os
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import KimaValueError

__all__ = ["run_sweep", "SweepResult", "code_version", "run_key", "local_workers", "connect",
           "atomic_write", "probe_task", "CODE_FILES_EXCLUDED"]

#: Modules of ``solver/fe`` that do not determine a run's result (post-processing, driver,
#: command line); editing them does not invalidate the cache.
CODE_FILES_EXCLUDED = ("sweep.py", "fit.py", "cli.py", "calibrate.py", "peer_kratos.py")

_FE_DIR = Path(__file__).resolve().parent


def atomic_write(path, data):
    """Write ``data`` (bytes or str) to ``path`` atomically.

    The content goes to a temporary file in the same folder, is flushed to
    disk and then renamed over ``path``: a reader (or a restarted sweep) sees
    either the old file or the complete new one, never a half-written file.

    Parameters
    ----------
    path : str or Path
        Destination.
    data : bytes or str
        Content (str is written as UTF-8).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, str):
        data = data.encode("utf-8")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _jsonable(obj):
    """Plain-JSON form of inputs/results (numpy scalars and arrays to floats and lists)."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else repr(v)  # JSON has no NaN/inf: keep them visible
    if isinstance(obj, (np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _canonical(obj):
    return json.dumps(_jsonable(obj), sort_keys=True, separators=(",", ":"))


def _package_version():
    """The package version (the one source, ``solver/_version.py``)."""
    from .._version import __version__

    return __version__


def code_version(extra_files=()):
    """Version string of the code that determines a run's result.

    The package version (``solver/_version.py``) plus the SHA-256 (first 16 hex digits) of
    the FE source files ``solver/fe/*.py`` (without :data:`CODE_FILES_EXCLUDED`)
    and of ``extra_files``.

    >>> code_version().startswith(_package_version() + "+fe.")
    True
    """
    h = hashlib.sha256()
    files = sorted(p for p in _FE_DIR.glob("*.py") if p.name not in CODE_FILES_EXCLUDED)
    for p in list(files) + [Path(f) for f in extra_files]:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return f"{_package_version()}+fe.{h.hexdigest()[:16]}"


def _func_id(func):
    name = f"{getattr(func, '__module__', '?')}.{getattr(func, '__qualname__', repr(func))}"
    try:
        src = inspect.getsource(func)
    except (OSError, TypeError):
        code = getattr(func, "__code__", None)
        src = code.co_code.hex() if code is not None else ""
    return name, hashlib.sha256(src.encode()).hexdigest()[:16]


def run_key(func, inputs, version=None):
    """Content hash (hex SHA-256) of one run: task function, inputs and code version.

    >>> run_key(probe_task, {"x": 1.0}) == run_key(probe_task, {"x": 1.0})
    True
    >>> run_key(probe_task, {"x": 1.0}) == run_key(probe_task, {"x": 1.5})
    False
    """
    name, src = _func_id(func)
    payload = {"func": name, "func_source": src, "inputs": inputs,
               "code": version if version is not None else code_version()}
    return hashlib.sha256(_canonical(payload).encode()).hexdigest()


def local_workers():
    """Number of worker processes for a local cluster: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def connect(scheduler=None, n_workers=None, processes=True, timeout=10.0):
    """A Dask client: to ``scheduler`` (address) or to a new local cluster.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:port``); ``None`` starts a
        :class:`distributed.LocalCluster`.
    n_workers : int, optional
        Local workers (default :func:`local_workers`), one thread each.
    processes : bool
        Local workers as processes (default) or threads of this process.
    timeout : float
        Seconds to wait for the scheduler [s].

    Returns
    -------
    (client, cluster)
        ``cluster`` is ``None`` for an external scheduler.

    Raises
    ------
    KimaValueError
        ``scheduler`` unreachable (one line naming the address).
    """
    import logging

    from distributed import Client, LocalCluster

    if scheduler is not None:
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise KimaValueError("scheduler", f"must be an address like tcp://host:8786, got {scheduler!r}")
        try:
            return Client(scheduler, timeout=timeout), None
        except (OSError, TimeoutError, ValueError) as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise KimaValueError("scheduler", f"no Dask scheduler reachable at {scheduler} ({msg})") from None
    n = local_workers() if n_workers is None else int(n_workers)
    if n < 1:
        raise KimaValueError("n_workers", f"must be >= 1 for a cluster, got {n}")
    # one FE thread per worker: a worker is one core's share (numba's parallel loops on an
    # oversubscribed machine were 5x slower than one thread, measured). Not NUMBA_NUM_THREADS: the
    # nanny sets these variables after the worker process has started, and when its main module
    # has already imported numba (the `kima` command does), numba refuses the changed value at
    # the next compilation; the engine reads KIMA_FE_THREADS at call time (explicit.thread_cap).
    env = {"KIMA_FE_THREADS": "1", "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    kw = {"env": env} if processes else {}
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=processes, dashboard_address=None,
                           silence_logs=logging.ERROR, **kw)
    return Client(cluster), cluster


def _execute(func, inputs):
    """Run one task on a worker; never raises (a failure comes back as a record)."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        result = func(**inputs)
        return {"status": "ok", "result": _jsonable(result), "error": "",
                "elapsed_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}
    except Exception as exc:  # noqa: BLE001 - reported with the inputs, the sweep goes on
        tb = traceback.format_exc(limit=8)
        return {"status": "failed", "result": None, "error": f"{type(exc).__name__}: {exc}",
                "traceback": tb, "elapsed_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}


@dataclass
class SweepResult:
    """Outcome of :func:`run_sweep`, one record per case in the order of the cases.

    Each record: ``inputs``, ``key``, ``status`` (``ok`` computed now, ``cached``
    read from the cache, ``failed``), ``result`` (the task's dict, ``None`` if
    failed), ``error``, ``elapsed_s`` (wall time of the run on its worker [s]), ``cpu_s`` (CPU
    time of the worker process for it [s]: on a shared machine the load-independent measure).
    """

    records: list
    cache_dir: Path
    wall_s: float = 0.0
    counts: dict = field(default_factory=dict)

    @property
    def failed(self):
        """Records of the failed runs."""
        return [r for r in self.records if r["status"] == "failed"]

    @property
    def results(self):
        """Result dicts in case order (``None`` for failed runs)."""
        return [r["result"] for r in self.records]

    def table(self):
        """Rows (dicts) of the status table: inputs, key, status, error, elapsed."""
        rows = []
        for r in self.records:
            row = {"key": r["key"][:12], "status": r["status"], "elapsed_s": round(r["elapsed_s"], 3),
                   "cpu_s": round(r.get("cpu_s", 0.0), 3), "error": r["error"]}
            row.update({k: v for k, v in r["inputs"].items() if not isinstance(v, (dict, list, str))
                        or (isinstance(v, str) and len(v) < 60)})
            rows.append(row)
        return rows

    def write_table(self, path):
        """Write :meth:`table` as CSV (atomically)."""
        import csv
        import io

        rows = self.table()
        names = []
        for r in rows:
            names += [k for k in r if k not in names]
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=names)
        w.writeheader()
        w.writerows(rows)
        atomic_write(path, buf.getvalue())


def _cache_path(cache_dir, key):
    return Path(cache_dir) / key[:2] / f"{key}.json"


def _load_cached(path, key):
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # unreadable: recompute (atomic writes make this a foreign file)
    if rec.get("key") != key or rec.get("status") != "ok":
        return None
    return rec


def run_sweep(func, cases, cache_dir, *, scheduler=None, client=None, n_workers=None, processes=True,
              progress=True, desc="sweep", version=None, timeout=10.0):
    """Run ``func(**case)`` for every case, one Dask task each, with a disk cache.

    Parameters
    ----------
    func : callable
        Task function of keyword arguments returning a JSON-able dict (numpy
        arrays become lists). Must be importable on the workers.
    cases : list of dict
        Inputs of each run (JSON-able: numbers, strings, lists, dicts).
    cache_dir : str or Path
        Cache folder (created). Reusing it resumes an interrupted sweep.
    scheduler : str, optional
        Address of a running Dask scheduler; default a local cluster.
    client : distributed.Client, optional
        Use this client (then ``scheduler``/``n_workers`` are ignored).
    n_workers : int, optional
        Local workers (default: the usable cores); ``0`` runs in this process
        without Dask.
    processes : bool
        Local workers as processes (default) or threads.
    progress : bool
        tqdm progress bar on stderr.
    desc : str
        Label of the progress bar.
    version : str, optional
        Code version in the key (default :func:`code_version`).
    timeout : float
        Seconds to wait for an external scheduler [s].

    Returns
    -------
    SweepResult
    """
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    cases = [dict(c) for c in cases]
    version = code_version() if version is None else version
    keys = [run_key(func, c, version) for c in cases]
    records = [None] * len(cases)
    todo = []
    for i, (case, key) in enumerate(zip(cases, keys)):
        rec = _load_cached(_cache_path(cache_dir, key), key)
        if rec is not None:
            records[i] = {"inputs": case, "key": key, "status": "cached", "result": rec["result"], "error": "",
                          "elapsed_s": float(rec.get("elapsed_s", 0.0)), "cpu_s": float(rec.get("cpu_s", 0.0))}
        else:
            todo.append(i)
    name, _ = _func_id(func)
    bar = tqdm(total=len(cases), initial=len(cases) - len(todo), desc=desc, unit="run", file=sys.stderr,
               disable=not progress, dynamic_ncols=True)
    bar.set_postfix(cached=len(cases) - len(todo), failed=0)
    nfail = 0

    def _store(i, out):
        nonlocal nfail
        key = keys[i]
        rec = {"inputs": cases[i], "key": key, "status": out["status"], "result": out["result"],
               "error": out["error"], "elapsed_s": out["elapsed_s"], "cpu_s": out.get("cpu_s", 0.0)}
        if out["status"] == "ok":
            atomic_write(_cache_path(cache_dir, key), json.dumps(
                {"key": key, "func": name, "code": version, "inputs": _jsonable(cases[i]), "status": "ok",
                 "result": out["result"], "elapsed_s": out["elapsed_s"], "cpu_s": out.get("cpu_s", 0.0)}))
        else:
            nfail += 1
            rec["traceback"] = out.get("traceback", "")
            bar.write(f"{desc}: run {key[:12]} failed with inputs "
                      f"{_short(cases[i])}: {out['error']}", file=sys.stderr)
        records[i] = rec
        bar.update(1)
        bar.set_postfix(cached=len(cases) - len(todo), failed=nfail)

    cluster = None
    try:
        if todo and client is None and n_workers == 0:
            for i in todo:
                _store(i, _execute(func, cases[i]))
        elif todo:
            from distributed import as_completed

            own = client is None
            if own:
                client, cluster = connect(scheduler, n_workers, processes, timeout)
            try:
                futs = {}
                for i in todo:
                    fut = client.submit(_execute, func, cases[i], key=f"{desc}-{keys[i][:16]}", pure=False)
                    futs[fut] = i
                for fut in as_completed(futs):
                    try:
                        out = fut.result()
                    except Exception as exc:  # worker lost, unpicklable task: still one failed run
                        out = {"status": "failed", "result": None, "error": f"{type(exc).__name__}: {exc}",
                               "elapsed_s": 0.0}
                    _store(futs[fut], out)
            finally:
                if own:
                    client.close()
                    if cluster is not None:
                        cluster.close()
    finally:
        bar.close()
    counts = {s: sum(r is not None and r["status"] == s for r in records) for s in ("ok", "cached", "failed")}
    return SweepResult(records=records, cache_dir=Path(cache_dir), wall_s=time.perf_counter() - t0, counts=counts)


def _short(case, width=160):
    s = ", ".join(f"{k}={v!r}" for k, v in case.items() if not (isinstance(v, str) and len(v) > 40))
    return s if len(s) <= width else s[:width - 3] + "..."


def probe_task(x, delay=0.0, work=0, counter=None, fail=False):
    """Cheap task for checking a sweep set-up (tests, benchmark, a new cluster).

    Parameters
    ----------
    x : float
        Input; the result is ``{"y": x**2}``.
    delay : float
        Seconds to sleep [s].
    work : int
        Iterations of a pure-Python busy loop (CPU load for scaling runs).
    counter : str, optional
        File to which ``x`` is appended, one line per call (counts recomputations).
    fail : bool
        Raise ``ValueError`` (failure isolation).

    Returns
    -------
    dict
    """
    if counter:
        with open(counter, "a") as fh:
            fh.write(f"{x!r}\n")
    if delay:
        time.sleep(delay)
    acc = 0.0
    for k in range(int(work)):
        acc += (k % 7) * 1e-9
    if fail:
        raise ValueError(f"probe failure requested for x={x}")
    return {"y": float(x) ** 2, "acc": acc, "pid": os.getpid()}
