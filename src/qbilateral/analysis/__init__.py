"""Analysis: realized closed-loop maps, internal stability, DC gains, frequency responses,
robustness to plant error.  Everything is computed from the implemented controller and a
true plant (nominal by default), never from the design Q alone.

Every name is imported from its module on first use: ``import qbilateral.analysis`` itself
costs nothing.  :func:`analyze` and :func:`stability` are the functions even after their
modules (``qbilateral/analysis/analyze.py``, ``stability.py``) were imported by their dotted
names (see :class:`qbilateral._LazyPackage`).
"""

from typing import TYPE_CHECKING

from .. import _lazy_exports

_EXPORTS = {
    "BILATERAL_ROWS": "analyze",
    "SENSORS": "closedloop",
    "ExactLoop": "closedloop",
    "margins": "performance",
    "methods_comparison": "performance",
    "transparency": "performance",
    "StabilityReport": "stability",
    "analyze": "analyze",
    "closed_loop_matrix": "closedloop",
    "closed_loop_poles": "closedloop",
    "dc_matrix": "analyze",
    "discrete_closed_loop_matrix": "closedloop",
    "discrete_closed_loop_poles": "closedloop",
    "exact_loop": "closedloop",
    "exact_map_stability": "stability",
    "frequency_grid": "frequency",
    "frequency_response": "frequency",
    "hurwitz_except_origin": "stability",
    "is_hurwitz": "stability",
    "max_difference": "frequency",
    "plant_state_space": "closedloop",
    "robust_stability_grid": "stability",
    "selector": "closedloop",
    "stability": "stability",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = _lazy_exports(__name__, _EXPORTS)

if TYPE_CHECKING:  # what static checkers see; at run time __getattr__ imports on first use
    from .analyze import BILATERAL_ROWS, analyze, dc_matrix
    from .closedloop import (
        SENSORS,
        ExactLoop,
        closed_loop_matrix,
        closed_loop_poles,
        discrete_closed_loop_matrix,
        discrete_closed_loop_poles,
        exact_loop,
        plant_state_space,
        selector,
    )
    from .frequency import frequency_grid, frequency_response, max_difference
    from .performance import margins, methods_comparison, transparency
    from .stability import StabilityReport, exact_map_stability, hurwitz_except_origin, is_hurwitz, robust_stability_grid, stability
