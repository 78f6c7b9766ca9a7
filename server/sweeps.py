"""Running a sweep (:mod:`grasp_explorer.engine.sweep`) on Dask, and its result table.

``run_sweep`` splits the points into chunks and evaluates them on a
``dask.distributed`` cluster — a local one by default (``workers`` processes,
one thread each), or an existing scheduler (``tcp://HOST:8786``; its workers
need ``grasp-explorer`` installed) — with a progress bar; ``serial=True`` runs
the same chunks in this process (the reference the tests compare with).  The
result is a :class:`SweepTable`, written as Parquet (pyarrow) or CSV, with the
sweep itself (its base model resolved) stored alongside so that any row can be
turned back into its model (:func:`grasp_explorer.engine.sweep.apply_point`).
"""

from __future__ import annotations

import csv
import functools
import io
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional, Union

from .engine.errors import ModelError
from .engine.sweep import Plan, chunks, evaluate, parse_sweep, plan, table_columns
from .presets import read_preset

#: Key of the sweep in a Parquet file's metadata, and the first line's prefix of a CSV table.
META_KEY = "grasp_explorer.sweep"
CSV_PREFIX = "# grasp-explorer sweep "


def resolve_base(sweep: dict) -> dict:
    """The sweep with ``base.preset`` replaced by that preset's model (``base.model``)."""
    parsed = parse_sweep(sweep)
    out = parsed.model_dump(mode="json", exclude_none=True)
    if parsed.base.preset is not None:
        try:
            model = read_preset(parsed.base.preset)
        except KeyError:
            raise ModelError.single(("base", "preset"), f"no preset named {parsed.base.preset!r}") from None
        out["base"] = {"model": model, "preset": parsed.base.preset}
    return out


def _plan_of(sweep: dict) -> Plan:
    base = sweep["base"]["model"]
    spec = dict(sweep, base={"model": base})
    return plan(spec, base)


@functools.lru_cache(maxsize=4)
def _cached_plan(key: str) -> Plan:
    return _plan_of(json.loads(key))


def evaluate_chunk(sweep_json: str, start: int, stop: int, batched: bool = True) -> list[dict]:
    """Rows ``start .. stop`` of a resolved sweep (given as JSON text); a worker plans a sweep once."""
    return evaluate(_cached_plan(sweep_json), start, stop, batched=batched)


@dataclass
class SweepTable:
    """The result: ``columns`` in order and one dict per point, plus the resolved sweep."""

    sweep: dict
    columns: list[str]
    rows: list[dict]

    def column(self, name: str) -> list:
        return [r.get(name) for r in self.rows]

    @property
    def base_model(self) -> dict:
        return self.sweep["base"]["model"]

    @property
    def spec(self):
        """The sweep as a validated :class:`~grasp_explorer.engine.sweep.Sweep` (its base the resolved model)."""
        return parse_sweep(dict(self.sweep, base={"model": self.base_model}))

    def model_of(self, row: Union[int, dict]) -> dict:
        """The model of one point (a row, or its index in ``rows``): the grasp to load."""
        from .engine.sweep import apply_point

        r = self.rows[row] if isinstance(row, int) else row
        return apply_point(self.base_model, self.spec, r)

    # ------------------------------------------------------------------ files
    def write(self, path: Union[str, Path]) -> Path:
        """Parquet for ``.parquet`` (CSV next to it, ``.csv``, when pyarrow is missing), else CSV."""
        path = Path(path)
        if path.suffix == ".parquet":
            try:
                import pyarrow  # noqa: F401
            except ImportError:
                path = path.with_suffix(".csv")
                print(f"pyarrow is not installed: writing CSV to {path}", file=sys.stderr)
            else:
                path.write_bytes(self.to_parquet())
                return path
        path.write_text(self.to_csv(), encoding="utf-8")
        return path

    def to_parquet(self) -> bytes:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pydict({c: self.column(c) for c in self.columns})
        table = table.replace_schema_metadata({META_KEY: json.dumps(self.sweep)})
        buf = io.BytesIO()
        pq.write_table(table, buf)
        return buf.getvalue()

    def to_csv(self) -> str:
        buf = io.StringIO()
        buf.write(CSV_PREFIX + json.dumps(self.sweep) + "\n")
        writer = csv.DictWriter(buf, fieldnames=self.columns, extrasaction="ignore", lineterminator="\n")
        writer.writeheader()
        for r in self.rows:
            writer.writerow({k: ("" if r.get(k) is None else repr(r[k]) if isinstance(r.get(k), float) else r[k])
                             for k in self.columns})
        return buf.getvalue()

    @classmethod
    def read(cls, data: Union[bytes, str, Path]) -> "SweepTable":
        """A table written by :meth:`write` (a path, or the file's bytes: Parquet or CSV)."""
        if isinstance(data, (str, Path)):
            data = Path(data).read_bytes()
        if data[:4] == b"PAR1":
            import pyarrow.parquet as pq

            table = pq.read_table(io.BytesIO(data))
            meta = (table.schema.metadata or {}).get(META_KEY.encode())
            if meta is None:
                raise ValueError("not a grasp-explorer sweep table (no sweep in its metadata)")
            cols = table.column_names
            return cls(sweep=json.loads(meta), columns=cols, rows=table.to_pylist())
        text = data.decode("utf-8")
        first, _, rest = text.partition("\n")
        if not first.startswith(CSV_PREFIX):
            raise ValueError("not a grasp-explorer sweep table (its first line is not the sweep)")
        sweep = json.loads(first[len(CSV_PREFIX):])
        reader = csv.DictReader(io.StringIO(rest))
        rows = [{k: ("" if k == "error" and v == "" else _parse_cell(v)) for k, v in r.items()} for r in reader]
        return cls(sweep=sweep, columns=list(reader.fieldnames or []), rows=rows)


def _parse_cell(v: str) -> Any:
    if v == "":
        return None
    if v in ("True", "False"):
        return v == "True"
    try:
        return int(v)
    except ValueError:
        pass
    try:
        return float(v)
    except ValueError:
        return v


def run_sweep(sweep: dict, *, scheduler: Optional[str] = None, workers: int = 2, chunk_size: Optional[int] = None,
              serial: bool = False, batched: bool = True, progress: bool = True,
              on_progress: Optional[Callable[[int, int], None]] = None) -> SweepTable:
    """Evaluate every point of ``sweep`` (see the module docstring); rows come back in point order."""
    resolved = resolve_base(sweep)
    p = _plan_of(resolved)  # validates everything here, before any worker starts
    n_workers = 1 if serial else max(int(workers), 1)
    size = chunk_size or max(8, min(256, math.ceil(p.n_points / (8 * n_workers))))
    ranges = chunks(p.n_points, size)
    key = json.dumps(resolved, sort_keys=True)
    bar = _progress(p.n_points, progress)
    done = 0

    def advance(k: int) -> None:
        nonlocal done
        done += k
        bar(k)
        if on_progress is not None:
            on_progress(done, p.n_points)

    results: dict[int, list[dict]] = {}
    try:
        if serial:
            for a, b in ranges:
                results[a] = evaluate(p, a, b, batched=batched)
                advance(b - a)
        else:
            from dask.distributed import Client, LocalCluster, as_completed

            cluster = None
            if scheduler is None:
                # Loopback only: neither the scheduler nor its dashboard is reachable from the network.
                cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address="127.0.0.1:0", silence_logs=40)
                client = Client(cluster)
            else:
                client = Client(scheduler)
            try:
                futures = {client.submit(evaluate_chunk, key, a, b, batched, pure=False): (a, b) for a, b in ranges}
                for fut in as_completed(futures):
                    a, b = futures[fut]
                    results[a] = fut.result()
                    advance(b - a)
            finally:
                client.close()
                if cluster is not None:
                    cluster.close()
    finally:
        bar(None)
    rows = [r for a, _ in ranges for r in results[a]]
    columns = table_columns(p)
    return SweepTable(sweep=resolved, columns=columns, rows=rows)


def _progress(total: int, enabled: bool):
    """A progress bar on stderr (tqdm); ``bar(k)`` advances, ``bar(None)`` closes."""
    if not enabled:
        return lambda k: None
    from tqdm import tqdm

    t = tqdm(total=total, unit="pt", desc="sweep", file=sys.stderr, dynamic_ncols=True)

    def bar(k):
        if k is None:
            t.close()
        else:
            t.update(k)
    return bar
