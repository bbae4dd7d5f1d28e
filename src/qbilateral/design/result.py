"""The result of a design: exact transfer matrix, minimal realization, discretization."""

from __future__ import annotations

from dataclasses import dataclass, field

from typing import TYPE_CHECKING

import numpy as np

from . import _rational as R
from ._qs import RationalMatrix
from .plants import Actuator
from .realization import ExactRealization, StateSpaceData

if TYPE_CHECKING:  # sympy is imported by sympy_matrix() and latex() only (0.3 s)
    import sympy as sp

__all__ = ["ControllerDesign", "OUTPUTS"]

#: Controller outputs of every preset: the torque commands [N m].
OUTPUTS = ("tau_m", "tau_s")


@dataclass
class ControllerDesign:
    """A designed controller, applied as ``u = -C y``.

    Attributes
    ----------
    preset : str
        Preset name (``"2ch-miso"``, ...), or ``"custom"``.
    parameters : dict
        Every parameter the design used, SI units (rad/s, kg m^2, N m s/rad, s).
    inputs : tuple of str
        Names of the measured signals y, in the order of C's columns.
    C : RationalMatrix over Q(s), 2 x len(inputs)
        The controller, exact, every element in lowest terms.
    parts : dict of str -> RationalMatrix
        Named sub-blocks: ``{"C": C}``, or ``{"C1": ..., "C2": ...}`` for the divided plant.
    design_q : dict of str -> RationalMatrix
        The design complementary sensitivities: ``{"Q": Q}`` or ``{"Q1": ..., "Q2": ...}``.
    master, slave : Actuator or None
        The nominal rigid sides the design used (None for a side that is not rigid).
    realization : ExactRealization
        The exact minimal realization (normalized frequency).
    ss : StateSpaceData
        Balanced minimal continuous realization (dt = 0); ``.to_control()`` for python-control.
    discrete : StateSpaceData or None
        Balanced discretization (dt = ts), if a sample time was given.
    device : qbilateral.device.Device
        The nominal device the design used (built from ``master``, ``slave`` when not given).
    """

    preset: str
    parameters: dict
    inputs: tuple
    C: RationalMatrix
    parts: dict
    design_q: dict
    master: Actuator
    slave: Actuator
    realization: ExactRealization
    ss: StateSpaceData
    discrete: StateSpaceData | None = None
    discretization: dict = field(default_factory=dict)
    device: object = None

    outputs = OUTPUTS
    sign = "u = -C y"

    def __post_init__(self):
        if self.device is None:
            from ..device import Device  # the device package builds on design.plants

            self.device = Device.rigid(self.master, self.slave)

    @property
    def order(self) -> int:
        """Number of states of the minimal realization."""
        return self.realization.order

    @property
    def mcmillan_degree(self) -> int:
        """McMillan degree of C, computed from its minors (independent of the realization)."""
        return R.mcmillan_degree(self.C)

    @property
    def formulation(self) -> str:
        """``"mimo"``, ``"miso"``, ``"mimo-divided"`` or ``"miso-divided"`` (``"4ch"`` is MIMO-shaped)."""
        return self.parameters.get("formulation", "custom")

    def to_control(self, discrete: bool = False):
        """python-control ``StateSpace`` of C (not negated), named signals."""
        if discrete:
            if self.discrete is None:
                raise ValueError("this design has no discretization (give ts)")
            return self.discrete.to_control()
        return self.ss.to_control()

    def tf_coefficients(self) -> list[list[dict]]:
        """``tf[i][j] = {"num": [...], "den": [...]}``, output i from input j, descending
        powers of s, monic denominators."""
        out = []
        for row in self.C.to_list():
            out.append([])
            for e in row:
                num, den = R.numer_denom_coeffs(e)
                out[-1].append({"num": [float(c) for c in num], "den": [float(c) for c in den]})
        return out

    def sympy_matrix(self, part: str | None = None) -> sp.Matrix:
        """Factored sympy form of C (or of a named part)."""
        import sympy as sp

        M = self.C if part is None else self.parts[part]
        return sp.Matrix([[R.to_expr(e) for e in row] for row in M.to_list()])

    def latex(self) -> str:
        """LaTeX of every element of every part, e.g. ``C^{(1)}_{12}(s) = ...``."""
        import sympy as sp

        lines = []
        for name, M in self.parts.items():
            sup = name[1:] if len(name) > 1 else ""
            for i, row in enumerate(M.to_list()):
                for j, e in enumerate(row):
                    label = f"C^{{({sup})}}_{{{i + 1}{j + 1}}}" if sup else f"C_{{{i + 1}{j + 1}}}"
                    lines.append(f"{label}(s) = {sp.latex(R.to_expr(e))}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The ``design --json`` document."""

        def mats(sys):
            return {k: np.asarray(getattr(sys, k)).tolist() for k in ("A", "B", "C", "D")}

        ctrl = {
            "inputs": list(self.inputs),
            "outputs": list(self.outputs),
            "sign": self.sign,
            "tf": self.tf_coefficients(),
            "ss": mats(self.ss),
            "order": self.order,
            "mcmillan_degree": self.mcmillan_degree,
        }
        if self.discrete is not None:
            ctrl["discrete"] = {"ts": float(self.discrete.dt), **self.discretization, **mats(self.discrete)}
        return {"preset": self.preset, "parameters": dict(self.parameters), "controller": ctrl}
