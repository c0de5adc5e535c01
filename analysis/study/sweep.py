"""Parameter sweeps and Monte Carlo of the closed loop, on Dask or serially.

``run_sweep(config, out)`` runs every case of a :class:`~analysis.study.sweep_config.SweepConfig`
(a grid or a random sample, see :mod:`analysis.study.sweep_config`) and writes, into ``out``:

- ``results.csv``: one row per finished case, appended and flushed the moment the case is back
  (``case`` id, ``status`` ok/failed, the swept parameters, the chosen metrics, ``wall_time_s``,
  ``error``);
- ``cases/<id>/metrics.json``: every metric of the case, its parameters and full options;
- ``summary.png``: the first metric against the swept parameters;
- ``sweep.json`` (what the columns and the base are, so a resume can check it is the same sweep)
  and ``config.toml`` (the config last run here).

Resume: the ids already in ``results.csv`` are skipped, so a sweep run again after an interrupt
(Ctrl-C, a killed client, ``max_cases``) runs only the rest; a grid or sample extended later runs
only the new cases. A case that raises, or whose run stops with an error, is a ``failed`` row and
the sweep goes on (``retry_failed`` runs those again). On Dask, a worker that dies mid-case is
restarted by its nanny and the scheduler gives the case to a worker again (up to
``distributed.scheduler.allowed-failures`` deaths, after which the case is a failed row saying
so); ``retries`` re-runs a task that raised outside the case (e.g. while unpickling).

Dask's LocalCluster starts its workers as forked processes on Linux (fast: they inherit the
imported package), as spawned ones elsewhere, which import the main module again: a script that
calls :func:`run_sweep` needs the ``if __name__ == "__main__":`` guard.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.engine.archive import atomic_path

if TYPE_CHECKING:  # the command line imports this module for add_command: keep that light
    from analysis.study.sweep_config import Case, SweepConfig

__all__ = ["ResultsTable", "SweepOutcome", "case_record", "prepare_loop", "read_results",
           "run_case", "run_sweep"]

OK, FAILED = "ok", "failed"
Runner = Callable[["Case", bool], dict]


def run_case(case: Case, check_path: bool = True) -> dict:
    """Run one case of a sweep (in a Dask worker or here); never raises.

    Parameters
    ----------
    case : Case
        The case (its id, swept parameters and full loop options).
    check_path : bool
        Refuse a path outside the wrench-feasible workspace before running it.

    Returns
    -------
    dict
        ``case``, ``status`` (``ok``/``failed``), ``error`` (text or None), ``metrics`` (every
        metric of :func:`analysis.study.metrics.loop_metrics`, also of a run that failed part-way;
        None when nothing ran), ``wall_time_s``, ``parameters``, ``options``, ``worker``.
    """
    from analysis.study.metrics import loop_metrics
    from analysis.study.run import check_path as path_check
    from cosim.loop.assembly import run_closed_loop

    start = time.perf_counter()
    metrics, error = None, None
    try:
        opts = case.loop_options()
        if check_path:
            path_check(opts)
        run = run_closed_loop(opts)
        error = run.message
        try:
            metrics = loop_metrics(run)
        except Exception as exc:  # a run that failed at once leaves too little to measure
            if error is None:
                raise
            error += f" (and no metrics: {type(exc).__name__}: {exc})"
    except Exception as exc:
        error = f"{type(exc).__name__}: {exc}"
    return case_record(case, error, metrics, time.perf_counter() - start)


def case_record(case: Case, error: str | None, metrics: dict | None, wall: float) -> dict:
    """What a case runner returns (``run_case``'s Returns), from its outcome."""
    return {"case": case.id, "status": OK if error is None else FAILED, "error": error,
            "metrics": metrics, "wall_time_s": wall, "parameters": case.parameters,
            "options": case.options, "worker": f"{platform.node()}:{os.getpid()}"}


def _cell(value: Any) -> str:
    """A value as CSV text: floats exactly (repr), lists as JSON, None as empty."""
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list | dict):
        return json.dumps(value)
    return str(value)


def _one_line(text: str | None) -> str:
    # One physical line per row, so a torn last line can be cut off safely on resume.
    return "" if text is None else " | ".join(text.strip().splitlines())


def _row(config: SweepConfig, record: dict) -> dict[str, str]:
    row = {"case": record["case"], "status": record["status"]}
    for name in config.parameters:
        value = record["parameters"][name]
        row[name] = "default" if value is None else _cell(value)
    metrics = record["metrics"] or {}
    for column, key, idx in config.metric_columns():
        value = metrics.get(key)
        if idx is not None:
            value = value[idx - 1] if isinstance(value, list) and idx <= len(value) else None
        row[column] = _cell(value)
    row["wall_time_s"] = f"{record['wall_time_s']:.3f}"
    row["error"] = _one_line(record["error"])
    return row


def columns_of(config: SweepConfig) -> list[str]:
    """The header of ``results.csv`` for ``config``."""
    return ["case", "status", *config.parameters, *(c for c, _, _ in config.metric_columns()),
            "wall_time_s", "error"]


class ResultsTable:
    """``results.csv``: created with its header, checked against it when it exists, appended one
    flushed row per finished case.

    Parameters
    ----------
    path : Path
        The CSV file.
    columns : list of str
        Its header; an existing file with another header is refused.
    """

    def __init__(self, path: Path, columns: list[str]) -> None:
        self.path = Path(path)
        self.columns = list(columns)
        if self.path.exists() and self.path.stat().st_size > 0:
            self._repair()
            with self.path.open(newline="") as f:
                header = next(csv.reader(f), [])
            if header != self.columns:
                raise ValueError(
                    f"{self.path} has the columns {header} but this sweep writes "
                    f"{self.columns}: it is another sweep's table; give another --out, or "
                    "delete the directory to start again")
        else:
            with self.path.open("w", newline="") as f:
                csv.writer(f).writerow(self.columns)

    def _repair(self) -> None:
        """Cut a torn last line (a client killed mid-write); its case runs again."""
        data = self.path.read_bytes()
        if not data.endswith(b"\n"):
            with self.path.open("r+b") as f:
                f.truncate(data.rfind(b"\n") + 1)

    def rows(self) -> list[dict[str, str]]:
        """Every complete row in file order (rows of another width are skipped)."""
        with self.path.open(newline="") as f:
            reader = csv.reader(f)
            next(reader, None)
            return [dict(zip(self.columns, r, strict=True)) for r in reader
                    if len(r) == len(self.columns)]

    def latest(self) -> dict[str, dict[str, str]]:
        """The last row of each case id."""
        return {r["case"]: r for r in self.rows()}

    def append(self, row: dict[str, str]) -> None:
        """Write one row and flush it to disk at once."""
        buf = io.StringIO()
        csv.writer(buf).writerow([row[c] for c in self.columns])
        with self.path.open("a", newline="") as f:
            f.write(buf.getvalue())
            f.flush()
            os.fsync(f.fileno())


def read_results(out: str | Path) -> list[dict[str, str]]:
    """The latest row per case of ``out/results.csv`` (text cells as written)."""
    path = Path(out) / "results.csv"
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        latest = {r["case"]: r for r in reader if None not in r.values()}
    return list(latest.values())


@dataclass
class SweepOutcome:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    total : int
        Cases in the config.
    skipped : int
        Already finished in ``out`` before this call.
    ran, ok, failed : int
        Cases run now, and how they ended.
    remaining : int
        Cases still to run (after ``max_cases``, or an interrupt).
    """

    out: Path
    total: int
    skipped: int
    ran: int
    ok: int
    failed: int
    remaining: int
    wall_time_s: float
    figure: Path | None


def _manifest(config: SweepConfig, out: Path) -> None:
    """Refuse to resume into a directory holding a sweep of another base."""
    path = out / "sweep.json"
    now = {"mode": config.mode, "parameters": config.parameters, "metrics": config.metrics,
           "base": config.base, "columns": columns_of(config)}
    if path.exists():
        before = json.loads(path.read_text())
        diff = sorted(k for k in set(before.get("base", {})) | set(config.base)
                      if before.get("base", {}).get(k) != config.base.get(k))
        if diff:
            raise ValueError(f"{out} holds a sweep whose [base] differs in {', '.join(diff)}; "
                             "its results would mix two sweeps: give another --out")
    path.write_text(json.dumps(now, indent=2))
    (out / "config.toml").write_text(config.source)


def _write_case(out: Path, record: dict) -> None:
    folder = out / "cases" / record["case"]
    folder.mkdir(parents=True, exist_ok=True)
    with atomic_path(folder / "metrics.json") as tmp:
        tmp.write_text(json.dumps({k: record[k] for k in (
            "case", "status", "error", "wall_time_s", "worker", "parameters", "metrics",
            "options")}, indent=2, default=str))


def _serial(cases: list[Case], runner: Runner, check: bool) -> Iterator[dict]:
    for case in cases:
        yield runner(case, check)


def _start_method() -> str:
    """How the LocalCluster starts its workers: forked on Linux, where a worker then starts
    with the case code already imported and the plant FMU's model description parsed (a
    spawned one imports Python, Dask and the package anew, a large share of a short sweep);
    spawned elsewhere (Dask's default)."""
    return "fork" if sys.platform.startswith("linux") else "spawn"


def prepare_loop() -> None:
    """Before the closed-loop cases run: build the plant FMU once here (workers then find a
    fresh FMU and only check its digest), import what a case runs and parse the FMU's model
    description, for forked workers to inherit."""
    import importlib

    from cosim.engine.fmu_cache import model_description
    from fmus import plant_fmu

    for module in ("analysis.study.metrics", "analysis.study.run", "cosim.loop.assembly"):
        importlib.import_module(module)
    model_description(plant_fmu())


def _dask(cases: list[Case], runner: Runner, check: bool, scheduler: str | None,
          workers: int, retries: int) -> Iterator[dict]:
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise ValueError(f"cannot connect to the Dask scheduler at {scheduler!r}: {exc} "
                             "(give its address as tcp://host:port)") from exc
    else:
        import dask

        # the workers' statistical profiler samples every thread's stack each 10 ms: a few
        # per cent of a core taken from the cases, for a dashboard no sweep opens
        with dask.config.set({"distributed.worker.multiprocessing-method": _start_method(),
                              "distributed.worker.profile.enabled": False}):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
        client = Client(cluster)
    try:
        token = uuid.uuid4().hex[:8]  # unique keys: a shared scheduler may know older ones
        futures = {client.submit(runner, case, check, key=f"cablecam-{case.id}-{token}",
                                 retries=retries): case for case in cases}
        for future in as_completed(futures):
            case = futures.pop(future)
            if future.status == "finished":
                record = future.result()
            else:  # the task itself died: KilledWorker after too many worker deaths, ...
                exc = future.exception()
                record = case_record(case, f"{type(exc).__name__}: {exc}", None, math.nan)
            future.release()
            yield record
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_sweep(config: SweepConfig, out: str | Path, *, scheduler: str | None = None,
              workers: int | None = None, serial: bool = False, max_cases: int | None = None,
              retry_failed: bool = False, progress: bool = True,
              runner: Runner = run_case,
              prepare: Callable[[], None] = prepare_loop) -> SweepOutcome:
    """Run the cases of ``config`` not yet finished in ``out`` and write each as it finishes.

    Parameters
    ----------
    config : SweepConfig
        From :func:`analysis.study.sweep_config.load_config`.
    out : path
        Output directory (created); an earlier run of the same sweep there is resumed.
    scheduler : str, optional
        Address of a running Dask scheduler; default a LocalCluster of ``workers`` processes.
    workers : int, optional
        Worker processes of the LocalCluster (default: the CPU count).
    serial : bool
        Run in this process, one case after the other, without Dask.
    max_cases : int, optional
        Run at most this many of the remaining cases (the rest wait for the next call).
    retry_failed : bool
        Run the cases recorded as failed again (their new row supersedes the old one).
    progress : bool
        Show a tqdm progress bar (on stderr).
    runner : callable
        ``runner(case, check_path) -> record``, the function that runs one case; the default
        :func:`run_case` runs the closed loop. It must be picklable for Dask.
    prepare : callable
        Called once here before the first case runs (and before a LocalCluster forks its
        workers, which inherit what it imported); the default :func:`prepare_loop` builds the
        plant FMU.

    Returns
    -------
    SweepOutcome
    """
    from tqdm import tqdm

    from analysis.study.sweep_figure import summary_figure

    if serial and scheduler:
        raise ValueError("serial and a scheduler address exclude each other: pick one")
    if max_cases is not None and max_cases < 0:
        raise ValueError(f"max_cases = {max_cases}: give a whole number >= 0")
    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise ValueError(f"workers = {workers}: give at least 1")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = ResultsTable(out / "results.csv", columns_of(config))
    _manifest(config, out)
    cases = config.cases()
    latest = table.latest()
    finished = {cid for cid, row in latest.items() if row["status"] == OK or not retry_failed}
    pending = [c for c in cases if c.id not in finished]
    todo = pending if max_cases is None else pending[:max_cases]
    counts = {OK: 0, FAILED: 0}
    start = time.perf_counter()
    if todo:
        prepare()
        bar = tqdm(total=len(cases), initial=len(cases) - len(pending), unit="case",
                   desc="sweep", disable=not progress, dynamic_ncols=True)
        results = (_serial(todo, runner, config.check_path) if serial else
                   _dask(todo, runner, config.check_path, scheduler, workers, config.retries))
        try:
            for record in results:
                _write_case(out, record)
                table.append(_row(config, record))
                counts[record["status"]] += 1
                bar.update(1)
                bar.set_postfix(failed=counts[FAILED], refresh=False)
        finally:
            results.close()
            bar.close()
    figure = None
    rows = [r for r in read_results(out) if r["case"] in {c.id for c in cases}]
    if rows:
        figure = summary_figure(rows, config.parameters, config.metrics[0], config.mode,
                                out / "summary.png").path
    ran = counts[OK] + counts[FAILED]
    return SweepOutcome(out, len(cases), len(cases) - len(pending), ran, counts[OK],
                        counts[FAILED], len(pending) - ran, time.perf_counter() - start, figure)
