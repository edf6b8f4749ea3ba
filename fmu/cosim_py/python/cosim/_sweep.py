"""`cosim.sweep`: one run per point of a parameter grid, on a Dask cluster, any
`concurrent.futures.Executor`, or a LocalCluster started for the sweep.

How the system reaches the workers: by default (`upload=True`) the driver packs it into bytes
(an .fmu or .ssp as it is; an .ssd with every FMU and .ssv it names, as an .ssp archive; the
input file beside it), Dask broadcasts them once to every worker (`Client.scatter`), and each
worker process writes them to a temporary directory of its own once. The broadcast is kept for
the next sweeps on the same client (the last 8 systems and input files, told apart by their
bytes' digest) while every worker holds it, so that a repeated sweep does not send the bytes
again; the packed bytes and their digest are kept too, while the bytes of every file in them
are the same, so that it does not pack or hash them again either. With
`upload=False` the
workers open the path they are given, which every worker must then see (a shared file system).

Points are batched into tasks, by default one per worker: on a small machine the scheduler and
the client share the cores with the workers, and every task costs them a round trip (on 2 cores,
64 points of 4 ms ran 1.67x faster on 2 workers than on 1 in one task per worker, 1.4x in four).
A batch takes every n-th point of the grid (n batches), so that a grid whose points cost more
along one of its axes still gives every task a like share of the work. The results of tasks that
finish together are fetched in one round trip. `batch_size` sets smaller tasks, for finer
progress and retries. Each worker thread loads the
system's FMUs once and reuses them for its points.
A point that fails becomes a row whose `status` is the error; a worker lost mid-sweep has its
task rerun by Dask on another worker; a task that kills every worker it runs on gives rows whose
status says so. The sweep is never lost.
"""
import atexit
import concurrent.futures
import hashlib
import io
import itertools
import math
import numbers
import os
import pathlib
import re
import shutil
import sys
import tempfile
import threading
import time
import weakref
import zipfile

from . import run

_MATERIALIZED = {}
_MATERIALIZE_LOCK = threading.Lock()
_WORKDIR = None
# Per client, the packages broadcast to its workers, by digest (see _broadcast).
_BROADCAST = weakref.WeakKeyDictionary()
_KEPT_BROADCASTS = 8
# The packed files of the last sweeps, by their files' paths, with those files' bytes (_packed).
_PACKED = {}
_PACKED_LOCK = threading.Lock()


def _points(grid):
    """The grid as a list of {name: value}: a dict of lists (full factorial), a list of dicts,
    or a pandas DataFrame (one point per row)."""
    if hasattr(grid, "to_dict") and hasattr(grid, "columns"):
        return [dict(p) for p in grid.to_dict(orient="records")]
    if isinstance(grid, dict):
        names = list(grid)
        values = [list(grid[n]) for n in names]
        return [dict(zip(names, combination)) for combination in itertools.product(*values)]
    points = list(grid)
    if not all(isinstance(p, dict) for p in points):
        raise TypeError("grid: expected a dict of lists, a list of dicts or a DataFrame")
    return [dict(p) for p in points]


_SOURCE = re.compile(r'source="([^"]*)"')


def _source_file(ssd, source):
    """The file an .ssd's `source` attribute names, resolved, or None where there is none."""
    path = (ssd.parent / source).resolve()
    return path if path.is_file() else None


def _ssd_as_ssp(ssd):
    """An .ssd and the files it names (FMUs, .ssv) as the bytes of an .ssp archive."""
    ssd = pathlib.Path(ssd)
    text = ssd.read_text()
    files = {}

    def relocate(match):
        path = _source_file(ssd, match.group(1))
        if path is None:
            return match.group(0)  # cosim reports the missing file by name
        if path not in files:
            files[path] = f"resources/{len(files)}_{path.name}"
        return f'source="{files[path]}"'

    text = _SOURCE.sub(relocate, text)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", text)
        for path, name in files.items():
            z.write(path, name)
    return buffer.getvalue()


def _ssd_sources(ssd):
    """The files an .ssd names (its `source` attributes) that exist, resolved."""
    found = (_source_file(ssd, s) for s in _SOURCE.findall(ssd.read_text()))
    return [p for p in found if p is not None]


def _packed(path):
    """("bytes", name, data, digest) for a file (an .ssd with the files it names as an .ssp),
    kept while the bytes of every file in it are the same: a repeated sweep reads them again
    (far cheaper than zipping and hashing) but neither packs nor hashes them again."""
    files = [path.resolve()]
    if path.suffix.lower() == ".ssd":
        files += _ssd_sources(path)
    key = tuple(str(f) for f in files)
    contents = [f.read_bytes() for f in files]
    kept = _PACKED.get(key)
    if kept is not None and kept[0] == contents:
        return kept[1]
    if path.suffix.lower() == ".ssd":
        data, name = _ssd_as_ssp(path), path.stem + ".ssp"
    else:
        data, name = contents[0], path.name
    package = ("bytes", name, data, hashlib.sha256(data).hexdigest())
    with _PACKED_LOCK:
        _PACKED.pop(key, None)
        _PACKED[key] = (contents, package)
        while len(_PACKED) > _KEPT_BROADCASTS:
            _PACKED.pop(next(iter(_PACKED)), None)
    return package


def _package(system, input_file, upload):
    """What a worker needs to run the system: ("path", ...) or ("bytes", name, data, digest)."""
    def pack(path):
        path = pathlib.Path(path)
        if not path.exists():
            raise FileNotFoundError(f"{path}: file not found")
        if not upload:
            return ("path", str(path.resolve()))
        return _packed(path)
    return pack(system), None if input_file is None else pack(input_file)


def _materialize(package):
    """The local path of a packed file, written once per worker process. Threads of one process
    (a ThreadPoolExecutor, a threaded Dask worker) share it: the lock keeps a second thread from
    rewriting the file while the first already reads it."""
    global _WORKDIR
    if package is None:
        return None
    if package[0] == "path":
        return package[1]
    _, name, data, digest = package
    with _MATERIALIZE_LOCK:
        if digest not in _MATERIALIZED:
            if _WORKDIR is None:
                _WORKDIR = tempfile.mkdtemp(prefix="cosim-sweep-")
                atexit.register(shutil.rmtree, _WORKDIR, True)
            folder = pathlib.Path(_WORKDIR) / digest[:16]
            folder.mkdir(exist_ok=True)
            (folder / name).write_bytes(data)
            _MATERIALIZED[digest] = str(folder / name)
        return _MATERIALIZED[digest]


def run_point(system, point, options):
    """One row: the point's values, each recorded variable's final value, the metrics' columns,
    `status` ("ok" or the error) and `wall_time` (s)."""
    row = dict(point)
    begin = time.perf_counter()
    try:
        result = run(system, options["stop_time"], step=options["step"],
                     algorithm=options["algorithm"], params={**options["params"], **point},
                     record=options["record"], start_time=options["start_time"],
                     input_file=options["input_file"], threads=1)
        for name, values in result.items():
            if name != "time":
                row[name] = values[-1].item() if hasattr(values[-1], "item") else values[-1]
        if options["metrics"] is not None:
            extra = options["metrics"](result)
            row.update(extra if isinstance(extra, dict) else {"metric": extra})
        row["status"] = "ok"
    except Exception as e:  # a failed point is a row with its error
        row["status"] = str(e) if type(e).__name__ == "CosimError" else f"{type(e).__name__}: {e}"
    row["wall_time"] = time.perf_counter() - begin
    return row


def run_batch(system_package, input_package, batch, options):
    """Runs (index, point) pairs one after another in this worker; returns (index, row) pairs."""
    options = dict(options, input_file=_materialize(input_package))
    system = _materialize(system_package)
    return [(index, run_point(system, point, options)) for index, point in batch]


def _interleaved(indexed, count):
    """The (index, point) pairs in `count` batches (fewer where there are fewer pairs), pair k in
    batch k mod `count`: neighbouring points of a grid cost alike, so every batch takes a share
    of each region of the grid and the tasks of one sweep end at about the same time (contiguous
    batches of a grid whose cost grows along it would leave one worker waiting for another)."""
    count = min(count, len(indexed))
    return [indexed[k::count] for k in range(count)]


def _workers(client):
    """The addresses of a Dask client's workers (None for an executor), and how many tasks run
    at once."""
    if hasattr(client, "scheduler_info"):
        addresses = set(client.scheduler_info().get("workers", {}))
        return addresses, max(1, len(addresses))
    return None, max(1, getattr(client, "_max_workers", None) or os.cpu_count() or 1)


class _Progress:
    def __init__(self, total, enabled):
        self.total, self.done, self.enabled = total, 0, enabled and total > 0
        self.begin = time.perf_counter()

    def advance(self, n):
        self.done += n
        if self.enabled:
            width = 30
            filled = int(width * self.done / self.total)
            sys.stderr.write(f"\rcosim.sweep [{'#' * filled}{'.' * (width - filled)}] "
                             f"{self.done}/{self.total} points, {time.perf_counter() - self.begin:.1f} s")
            if self.done == self.total:
                sys.stderr.write("\n")
            sys.stderr.flush()


def _broadcast(client, package, workers):
    """`package` on every worker of `client` (`workers`, their addresses): the futures of an
    earlier broadcast of the same bytes while every worker still holds them, else a new
    broadcast, kept for the next sweeps."""
    if package is None:
        return None
    if package[0] == "path":
        return client.scatter(package, broadcast=True)
    digest = package[-1]
    try:
        kept = _BROADCAST.setdefault(client, {})
    except TypeError:  # a client that cannot be referenced weakly: broadcast every time
        return client.scatter(package, broadcast=True)
    future = kept.get(digest)
    if future is not None and _on_every_worker(client, future, workers):
        return future
    future = client.scatter(package, broadcast=True)
    kept.pop(digest, None)
    kept[digest] = future
    while len(kept) > _KEPT_BROADCASTS:
        kept.pop(next(iter(kept)))
    return future


def _on_every_worker(client, futures, workers):
    """Whether every one of `workers` holds every one of `futures` (scattering a tuple gives
    a tuple of futures, one per item): a worker restarted since, or a new one, has not."""
    if not all(f.status == "finished" for f in futures):
        return False
    holders = client.who_has(list(futures))
    return all(workers <= set(holders.get(f.key, ())) for f in futures)


def _gathered(client, futures):
    """{key: result} of finished Dask futures, fetched together; empty where that fetch raises
    (Dask reruns the tasks of a lost worker itself, so this is a result that cannot be fetched
    or unpickled here), and the futures are then fetched one by one, each failure its own."""
    if not futures:
        return {}
    try:
        return {f.key: r for f, r in zip(futures, client.gather(futures))}
    except Exception:
        return {}


def _outcome(future):
    """A finished future's result, or the exception it raised."""
    try:
        return future.result()
    except Exception as e:
        return e


def _submit_all(client, addresses, system_package, input_package, batches, options):
    """Submits the batches; returns (futures, as_completed, future -> batch)."""
    try:
        from distributed import Client
        from distributed import as_completed as dask_as_completed
    except ImportError:
        Client = None
    if Client is not None and isinstance(client, Client):
        system_ref = _broadcast(client, system_package, addresses)
        input_ref = _broadcast(client, input_package, addresses)
        futures = [client.submit(run_batch, system_ref, input_ref, b, options, pure=False)
                   for b in batches]
        # The results are fetched in this thread, where a failed fetch raises (with_results=True
        # would log it and never yield the future): those of the tasks that finished together in
        # one gather (one round trip), the others one by one.
        def completed(fs):
            for batch in dask_as_completed(fs).batches():
                results = _gathered(client, [f for f in batch if f.status == "finished"])
                for f in batch:
                    yield f, results[f.key] if f.key in results else _outcome(f)
        return futures, completed, {f.key: b for f, b in zip(futures, batches)}
    if isinstance(client, concurrent.futures.Executor):
        futures = [client.submit(run_batch, system_package, input_package, b, options)
                   for b in batches]
        def completed(fs):
            for f in concurrent.futures.as_completed(fs):
                yield f, _outcome(f)
        return futures, completed, {id(f): b for f, b in zip(futures, batches)}
    raise TypeError(f"client: expected a dask.distributed.Client or a concurrent.futures.Executor, "
                    f"got {type(client).__name__}")


def sweep(system, grid, stop_time=None, *, step=None, algorithm="jacobi", params=None,
          record=None, metrics=None, client=None, batch_size=None, upload=True, progress=True,
          start_time=None, input_file=None):
    """Runs `system` once per point of `grid`; returns a pandas DataFrame, one row per point in
    the grid's order.

    system      an .ssp, an .ssd (its FMUs travel with it) or a single .fmu
    grid        {name: [values]} (full factorial), a list of {name: value}, or a DataFrame;
                names as `cosim.run`'s params name variables
    stop_time, step, algorithm, start_time, input_file: as for `cosim.run`
    params      values common to every point
    record      variables whose final values become columns [default: every output]
    metrics     a function of `cosim.run`'s result dict returning {column: value} (or one value,
                the column "metric"); it runs on the workers, so it must be picklable there
    client      a dask.distributed.Client or a concurrent.futures.Executor; without one a
                LocalCluster with one single-threaded worker process per core is started and closed
    batch_size  at most this many points per task [default: one task per worker, each every
                n-th point of the grid]
    upload      send the system to the workers (True) or let them open its path (False)
    progress    a progress bar on stderr

    Columns: the grid's names, the recorded variables' final values, the metrics' columns,
    `status` ("ok" or the error) and `wall_time` (s, the run as its worker timed it).
    """
    import pandas as pd

    whole = isinstance(batch_size, numbers.Integral) and not isinstance(batch_size, bool)
    if batch_size is not None and (not whole or batch_size < 1):
        raise ValueError(f"batch_size: expected a whole number of points of at least 1, got "
                         f"{batch_size!r}")
    points = _points(grid)
    system_package, input_package = _package(system, input_file, upload)
    options = {"stop_time": None if stop_time is None else float(stop_time),
               "step": None if step is None else float(step), "algorithm": algorithm,
               "params": dict(params or {}), "record": list(record or []), "metrics": metrics,
               "start_time": start_time}
    own = None
    if client is None:
        import logging

        from distributed import Client, LocalCluster
        cores = os.cpu_count() or 1
        own = LocalCluster(n_workers=cores, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=logging.ERROR)
        client = Client(own)
    try:
        addresses, workers = _workers(client)
        count = workers if batch_size is None else math.ceil(len(points) / int(batch_size))
        batches = _interleaved(list(enumerate(points)), count)
        futures, completed, batch_of = _submit_all(client, addresses, system_package,
                                                   input_package, batches, options)
        bar = _Progress(len(points), progress)
        rows = {}
        for future, outcome in completed(futures):
            batch = batch_of[future.key if hasattr(future, "key") else id(future)]
            if isinstance(outcome, BaseException):  # the task itself died (e.g. every worker
                for index, point in batch:          # it ran on)
                    rows[index] = {**point, "status": f"{type(outcome).__name__}: {outcome}",
                                   "wall_time": float("nan")}
            else:
                for index, row in outcome:
                    rows[index] = row
            bar.advance(len(batch))
    finally:
        if own is not None:
            client.close()
            own.close()
    frame = pd.DataFrame([rows[i] for i in range(len(points))])
    first = list(points[0]) if points else []
    last = [c for c in ("status", "wall_time") if c in frame.columns]
    middle = [c for c in frame.columns if c not in first and c not in last]
    return frame[first + middle + last]
