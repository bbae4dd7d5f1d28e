"""Sweeps, Monte Carlo and sampling studies over design and scenario keys (docs/sweep.md).

- :func:`load_spec` ``(path) -> SweepSpec``: read and validate a spec (every point checked).
- :func:`run_sweep` ``(spec, out, workers=, scheduler=, dask_local=, restart=, ...)``: run or
  resume a sweep into a directory; results stream into a Parquet dataset, one row per point.
- :func:`read_results` ``(out) -> pyarrow.Table``: the dataset of a sweep directory.
- :func:`pareto_front` ``(x, y)``: indices of the non-dominated points (both minimized).
- :mod:`qbilateral.sweep.tune`: ``qbilateral tune`` (differential evolution over design
  parameters through the same executors and dataset).

The names are imported on first use, so that ``qbilateral.sweep.cli`` (the command-line
parser, built at every ``qbilateral`` start) costs no numpy, pyarrow or multiprocessing
import.
"""

from typing import TYPE_CHECKING

from .. import _lazy_exports

_EXPORTS = {
    "pareto_front": "report",
    "SweepResult": "runner",
    "run_sweep": "runner",
    "DESIGN_FACTS": "spec",
    "METRICS": "spec",
    "Axis": "spec",
    "SweepSpec": "spec",
    "load_spec": "spec",
    "parse_spec": "spec",
    "read_results": "store",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = _lazy_exports(__name__, _EXPORTS)

if TYPE_CHECKING:  # what static checkers see; at run time __getattr__ imports on first use
    from .report import pareto_front
    from .runner import SweepResult, run_sweep
    from .spec import DESIGN_FACTS, METRICS, Axis, SweepSpec, load_spec, parse_spec
    from .store import read_results
