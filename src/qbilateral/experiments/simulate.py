"""``qbilateral simulate``: one scenario, its signals, metrics and plots in a directory.

The run is streamed (``qbilateral.sim.iter_chunks``): each chunk of logged rows goes to the
signal files and the online metrics (:class:`~qbilateral.experiments.metrics.OnlineMetrics`)
and is dropped, so the memory held does not grow with the simulated duration (docs/sim.md
"Logging and memory"; benchmarks/sim_memory.py measures it).
"""

from __future__ import annotations

import csv
import json
import math
import zipfile
from pathlib import Path

import numpy as np

from .._errors import ParameterError, check_finite_document
from .._io import staged_output_dir, write_atomic
from .figures import RUN_FIGURE_SIGNALS, plot_run
from .metrics import OnlineMetrics
from .scenarios import load_experiment, method_config

__all__ = ["simulate_to_dir", "MAX_OUTPUT_ROWS", "FIGURE_POINTS", "SignalWriter", "Decimator"]


#: Largest number of logged rows ``simulate --out`` writes (signals.csv: about 0.5 kB a
#: row, so 0.5 GB at most; and one column of signals.npz, 8 MB, is what its writer holds);
#: use ``log.every`` (``timing.log_every``) to decimate a longer run.
MAX_OUTPUT_ROWS = 1_000_000
#: Most rows of the decimated copy the figures are drawn from (per signal).
FIGURE_POINTS = 20_000
#: Rows per streamed chunk: 24 signals x 8192 rows x 8 B = 1.6 MB (and a copy of it).
CHUNK_ROWS = 8192


class SignalWriter:
    """signals.csv, signals.parquet and signals.npz of the chosen columns, written chunk by
    chunk.

    The CSV has a header line of the names, then one line per row, every value as Python
    writes a float (shortest round-trip form; contact as 1.0 / 0.0).  The Parquet file
    (pyarrow.parquet.ParquetWriter) has one row group per chunk, float64 columns and
    ``contact`` as bool; pandas, polars and MATLAB (parquetread) read it.  The npz
    (``numpy.load`` gives one array per signal) needs each column whole and in one piece,
    so every column is appended to a raw file of its own beside the npz as the chunks come,
    and :meth:`close` copies them into the npz's members block by block and removes them:
    nothing holds more than one chunk (reading the columns back from the Parquet file
    instead made pyarrow's buffers grow the process by tens of MB in a long run).

    Parameters
    ----------
    csv_path, parquet_path, npz_path : path
        The files (created, or replaced).
    columns : sequence of str
        The signal names written, in order.
    """

    #: bytes copied at a time from a raw column into the npz
    COPY_BLOCK = 1 << 20

    def __init__(self, csv_path, parquet_path, npz_path, columns):
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.columns = tuple(columns)
        self._pa = pa
        self._schema = pa.schema([(c, pa.bool_() if c == "contact" else pa.float64()) for c in self.columns])
        self._dtypes = [np.dtype(bool) if c == "contact" else np.dtype(np.float64) for c in self.columns]
        self._npz_path = Path(npz_path)
        self._raw_paths = [self._npz_path.with_name(f".{self._npz_path.name}.{i}.raw") for i in range(len(self.columns))]
        self._raw = [open(rp, "wb") for rp in self._raw_paths]
        self._csv_file = open(csv_path, "w", newline="")
        self._csv = csv.writer(self._csv_file)
        self._csv.writerow(self.columns)
        self._pq = pq.ParquetWriter(str(parquet_path), self._schema)
        self.rows = 0

    def write(self, chunk: dict) -> None:
        """Append the rows of ``chunk`` (columns by name, equal lengths)."""
        cols = [np.asarray(chunk[c]) for c in self.columns]
        # csv writes a Python float with repr(): the same text as repr(float(x)) per value;
        # in slices, so that the Python floats of a whole chunk are never alive at once
        for i in range(0, len(cols[0]) if cols else 0, 4096):
            self._csv.writerows(zip(*(np.asarray(c[i : i + 4096], dtype=float).tolist() for c in cols)))
        self._pq.write_table(self._pa.Table.from_arrays([self._pa.array(c) for c in cols], schema=self._schema))
        for f, c, dtype in zip(self._raw, cols, self._dtypes):
            f.write(np.ascontiguousarray(c, dtype=dtype).tobytes())
        self.rows += len(cols[0]) if cols else 0

    def _write_npz(self) -> None:
        """The npz from the raw columns: each member an .npy header for the column's length
        and dtype, then the column's bytes."""
        with zipfile.ZipFile(self._npz_path, "w", compression=zipfile.ZIP_DEFLATED, allowZip64=True) as zf:
            for name, dtype, rp in zip(self.columns, self._dtypes, self._raw_paths):
                header = {"descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False, "shape": (self.rows,)}
                with zf.open(f"{name}.npy", "w", force_zip64=True) as f, open(rp, "rb") as raw:
                    np.lib.format.write_array_header_1_0(f, header)
                    while block := raw.read(self.COPY_BLOCK):
                        f.write(block)

    def close(self, complete: bool = True) -> None:
        """Finish the files (the Parquet footer, the npz unless ``complete`` is false: the
        run failed and its output set is dropped) and remove the raw columns."""
        try:
            for f in self._raw:
                f.close()  # flushed: the npz reads them back
            self._pq.close()
            self._csv_file.close()
            if complete:
                self._write_npz()
        finally:
            for rp in self._raw_paths:
                rp.unlink(missing_ok=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(complete=exc_type is None)


class Decimator:
    """A copy of a streamed run with at most ``points`` rows: every ``stride``-th row
    (stride = ceil(n_rows / points)), kept online for the figures.

    Parameters
    ----------
    n_rows : int
        The rows the run will log.
    points : int
        The most rows kept.
    """

    def __init__(self, n_rows: int, points: int = FIGURE_POINTS):
        self.stride = max(1, math.ceil(n_rows / points))
        self._seen = 0
        self._parts: dict = {}

    def update(self, chunk: dict) -> None:
        """Keep the chunk's rows whose run-wide index is a multiple of the stride."""
        n = len(chunk["t"])
        first = (-self._seen) % self.stride
        for k, v in chunk.items():
            self._parts.setdefault(k, []).append(np.asarray(v)[first :: self.stride].copy())
        self._seen += n

    def result(self) -> dict:
        """The kept rows, one array per signal."""
        return {k: np.concatenate(v) for k, v in self._parts.items()}


def _signals_needed(columns) -> tuple:
    """The signals a ``simulate --out`` run logs: the files' ``columns``, and what the
    online metrics and the figures read, in the core's column order."""
    from ..sim.config import LOG_SIGNAL_NAMES
    from ..sim.core import METRIC_SIGNALS

    want = {*columns, *METRIC_SIGNALS, *RUN_FIGURE_SIGNALS}
    return tuple(n for n in LOG_SIGNAL_NAMES if n in want)


def simulate_to_dir(scenario, out_dir, method: int | None = None, realization: str | None = None) -> list[str]:
    """Simulate ``scenario`` and write into ``out_dir``:

    - ``signals.csv``, ``signals.parquet`` and ``signals.npz``: ``t`` and the signals of
      ``[log] signals`` (default every logged signal, docs/sim.md), SI units, one row per
      ``log.every`` samples; streamed to disk chunk by chunk (the npz's columns through
      raw files of their own, :class:`SignalWriter`);
    - ``metrics.json``: the paper's metrics (RMS/max of theta_e, tau_e1, tau_e2, tau_e) and
      the input oscillation, SI units, computed online over every logged row, with the
      scenario and design that made them;
    - ``<name>_response.png`` (Fig. 6 layout) and ``<name>_torques.png``, drawn from a copy
      decimated online to at most :data:`FIGURE_POINTS` rows.

    ``out_dir`` is checked before the work (its staging directory is made first) and
    written as one set (:func:`qbilateral._io.staged_output_dir`): after an error it is as
    it was.
    Returns the lines to print (one per file written).
    """
    from ..sim import iter_chunks

    out = Path(out_dir)
    # the staging directory is made first: an unusable location fails before the work,
    # and an error (Ctrl-C included) at any point leaves out_dir as it was
    with staged_output_dir(out, "out") as stage:
        exp = load_experiment(scenario)
        cfg, d = method_config(exp, method, realization)
        if cfg.timing.n_rows > MAX_OUTPUT_ROWS:
            key = "log.every" if cfg.log.every is not None else "timing.log_every"
            raise ParameterError(
                key,
                cfg.timing.log_every,
                f">= {-(-cfg.timing.n_samples // MAX_OUTPUT_ROWS)} for {cfg.timing.n_samples} samples "
                f"(simulate --out writes at most {MAX_OUTPUT_ROWS} rows)",
            )
        acc = OnlineMetrics(cfg.timing.ts)
        keep = Decimator(cfg.timing.n_rows, FIGURE_POINTS)
        with SignalWriter(stage / "signals.csv", stage / "signals.parquet", stage / "signals.npz", cfg.log.columns) as w:
            for chunk in iter_chunks(cfg, d, chunk_rows=CHUNK_ROWS, signals=_signals_needed(cfg.log.columns)):
                w.write(chunk)
                acc.update(chunk)
                keep.update(chunk)
        met = acc.result()
        doc = {
            "scenario": str(exp.path),
            "method": method,
            "preset": d.preset,
            "realization": d.discretization.get("realization", "balanced"),
            "duration": float(acc.t_last),
            "units": {"theta_e": "rad", "tau_e1": "N m", "tau_e2": "N m", "tau_e": "N m", "input_oscillation": "N m"},
            **met,
        }
        check_finite_document("metrics", doc)
        label = f"method {method}" if method else d.preset
        title = f"{cfg.meta.name or exp.path.stem}: {label}"
        stem = f"{exp.path.stem}_{'m%d' % method if method else d.preset}"
        write_atomic(stage / "metrics.json", (json.dumps(doc, indent=1, allow_nan=False) + "\n").encode())
        figs = [Path(f).name for f in plot_run(keep.result(), str(stage / stem), title)]
    files = ("signals.csv", "signals.parquet", "signals.npz", "metrics.json")
    return [*(str(out / f) for f in files), *(str(out / f) for f in figs)]
