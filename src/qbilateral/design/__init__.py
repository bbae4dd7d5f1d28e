"""Design: exact Q-parameterized synthesis of the paper's controllers.

Public API (re-exported from the private modules):

- :func:`design`, :func:`custom_design` (any rational Q), :class:`DesignParameters`, :data:`PRESETS`, :data:`PAPER_METHODS`
- plants: :class:`Actuator`, :func:`plant_mimo`, :func:`plant_miso`, :func:`divided_plant_mimo`,
  :func:`divided_plant_miso`
- Q filters: :func:`lowpass`, :func:`offdiagonal_q`, :func:`user_q_matrix`
- synthesis: :func:`q_controller` ((12)), :func:`divided_q_controllers` ((47), (48)),
  :func:`four_channel_controller` ((5)-(6))
- realization: :func:`exact_minimal_realization`, :func:`balance`, :func:`discretize`

Every name is imported from its module on first use (the exact synthesis needs python-flint,
the realization scipy.linalg): ``import qbilateral.design`` itself costs nothing.
"""

from typing import TYPE_CHECKING

from .. import _lazy_exports

_EXPORTS = {
    "Actuator": "plants",
    "ControllerDesign": "result",
    "DesignParameters": "presets",
    "FourChannelGains": "fourchannel",
    "PAPER_METHODS": "presets",
    "PAPER_NOMINAL": "plants",
    "PRESETS": "presets",
    "balance": "realization",
    "custom_design": "presets",
    "design": "presets",
    "discretize": "realization",
    "divided_plant_miso": "plants",
    "divided_plant_mimo": "plants",
    "divided_q_controllers": "synthesis",
    "exact_minimal_realization": "realization",
    "four_channel_controller": "fourchannel",
    "lowpass": "qfilters",
    "offdiagonal_q": "qfilters",
    "plant_miso": "plants",
    "plant_mimo": "plants",
    "preset_inputs": "presets",
    "q_controller": "synthesis",
    "user_q_matrix": "qfilters",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = _lazy_exports(__name__, _EXPORTS)

if TYPE_CHECKING:  # what static checkers see; at run time __getattr__ imports on first use
    from .fourchannel import FourChannelGains, four_channel_controller
    from .plants import PAPER_NOMINAL, Actuator, divided_plant_miso, divided_plant_mimo, plant_miso, plant_mimo
    from .presets import PAPER_METHODS, PRESETS, DesignParameters, custom_design, design, preset_inputs
    from .qfilters import lowpass, offdiagonal_q, user_q_matrix
    from .realization import balance, discretize, exact_minimal_realization
    from .result import ControllerDesign
    from .synthesis import divided_q_controllers, q_controller
