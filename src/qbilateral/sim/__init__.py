"""Simulation: the closed bilateral loop, run entirely in the C core (csrc/, docs/sim.md).

- :func:`simulate` ``(config, design=None) -> dict[str, numpy.ndarray]``: one run.
- :func:`simulate_batch` ``([(config, design), ...], workers=2, logs=False) -> list``: runs
  in threads; each result the run's metrics (online), or its whole log with ``logs=True``.
- :func:`iter_chunks`, :func:`simulate_stream`, :func:`simulate_metrics`: one run in chunks
  of logged rows (memory bounded whatever the duration), bit for bit :func:`simulate`.
- :class:`ScenarioConfig` (``ScenarioConfig.from_dict(d)``, :func:`load_scenario` ``(path)``):
  the scenario of docs/scenario-schema.md, every value range-checked.
- :func:`design_for` ``(config)``: the controller a scenario names.
- :func:`ss_filter`: the core's controller block over a signal (parity with scipy).

The scenario and run names are imported from their modules on first use (numpy; the
design a run needs, python-flint): ``import qbilateral.sim`` itself costs nothing.
"""

from typing import TYPE_CHECKING

from .. import _lazy_exports
from ._native import NativeLibraryError, signal_names

_EXPORTS = {
    "DESIGN_KEYS": "config",
    "ENVIRONMENT_PRESETS": "config",
    "AccelerometerConfig": "config",
    "ActuatorConfig": "config",
    "ControllerConfig": "config",
    "EncoderConfig": "config",
    "EnvironmentConfig": "config",
    "EvaluationConfig": "config",
    "FeedforwardConfig": "config",
    "LinkConfig": "config",
    "MetaConfig": "config",
    "MotionConfig": "config",
    "LogConfig": "config",
    "NoiseConfig": "config",
    "OperatorConfig": "config",
    "OperatorTorqueConfig": "config",
    "PlantConfig": "config",
    "RotorConfig": "config",
    "ScenarioConfig": "config",
    "TimingConfig": "config",
    "load_scenario": "config",
    "SimulationDiverged": "core",
    "build_params": "core",
    "design_for": "core",
    "iter_chunks": "core",
    "simulate": "core",
    "simulate_batch": "core",
    "simulate_metrics": "core",
    "simulate_stream": "core",
    "ss_filter": "core",
}
__all__ = sorted([*_EXPORTS, "NativeLibraryError", "signal_names"])
__getattr__, __dir__ = _lazy_exports(__name__, _EXPORTS)

if TYPE_CHECKING:  # what static checkers see; at run time __getattr__ imports on first use
    from .config import (
        DESIGN_KEYS,
        ENVIRONMENT_PRESETS,
        AccelerometerConfig,
        ActuatorConfig,
        ControllerConfig,
        EncoderConfig,
        EnvironmentConfig,
        EvaluationConfig,
        FeedforwardConfig,
        LinkConfig,
        MetaConfig,
        MotionConfig,
        LogConfig,
        NoiseConfig,
        OperatorConfig,
        OperatorTorqueConfig,
        PlantConfig,
        RotorConfig,
        ScenarioConfig,
        TimingConfig,
        load_scenario,
    )
    from .core import (
        SimulationDiverged,
        build_params,
        design_for,
        iter_chunks,
        simulate,
        simulate_batch,
        simulate_metrics,
        simulate_stream,
        ss_filter,
    )
