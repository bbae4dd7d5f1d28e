"""The DOB-form realization of a Q-based controller ("beyond the paper", Section V).

The paper attributes the larger position error of its 2ch controllers to "the equivalent
third-order DOB" and says a minimal realization "in the DOB manner" would fix it, without
showing one.  The DOB form implements ``C = (I - Q)^-1 Q P^+`` as the disturbance-observer
loop of the paper's Fig. 3,

    u = Q u - Q P^+ y                       (non-divided)
    u = Q1 u - (Q1 - Q2) P1^+ omega - Q2 P1^+ P2^+ y     (divided plant)

i.e. a block ``G_dob = [Q, -Q P^+]`` (or ``[Q1, -(Q1 - Q2) P1^+, -Q2 P1^+ P2^+]``) whose
first input is the controller's own torque command.  Solving the loop gives back
``u = -C y`` exactly, so in a linear loop the DOB form is *the same controller*; its states
are the Q-filter states instead of the balanced states of C, which matters only where
numbers are not exact (round-off, quantization) or the loop is not linear.

Here ``G_dob`` is realized minimally and exactly (:func:`exact_minimal_realization`),
discretized like the design (Tustin or ZOH), and the torque loop is closed algebraically in
discrete time:  with ``x+ = A x + B_u u + B_y y``, ``u = C x + D_u u + D_y y``,

    u = (I - D_u)^-1 (C x + D_y y).

Tustin maps s to z bilinearly, and closing the loop is rational algebra, so the discrete
DOB form equals the Tustin discretization of C (up to round-off).  The result is returned
in the package's sign convention (``v = C y``, ``u = -v``) as a :class:`StateSpaceData`.
"""

from __future__ import annotations

import numpy as np
from .._errors import ParameterError
from . import _rational as R
from ._qs import RationalMatrix
from .realization import StateSpaceData, balance, discretize, exact_minimal_realization

__all__ = ["dob_form_block", "dob_form_discrete"]


def dob_form_block(design) -> RationalMatrix:
    """``G_dob`` over Q(s): inputs ``[tau_m, tau_s]`` (the torque fed back) and then the
    controller inputs of ``design``; outputs ``[tau_m, tau_s]``."""
    from .presets import formulation_plants

    f = design.formulation
    if f in ("miso", "mimo"):
        Q = design.design_q["Q"]
        (P,) = formulation_plants(design.device, f)
        return R.hstack(Q, -(Q * R.pseudo_inverse(P)))
    if f in ("miso-divided", "mimo-divided"):
        Q1, Q2 = design.design_q["Q1"], design.design_q["Q2"]
        P1, P2 = formulation_plants(design.device, f)
        P1p = R.pseudo_inverse(P1)
        return R.hstack(Q1, -((Q1 - Q2) * P1p), -(Q2 * P1p * R.pseudo_inverse(P2)))
    raise ParameterError("realization", "dob", "used with the 2ch presets (the 4ch baseline is already in DOB form)")


def dob_form_discrete(design, ts: float, method: str = "tustin", prewarp: float | None = None) -> tuple[StateSpaceData, int]:
    """Discrete DOB-form controller (``v = C y``, ``u = -v``) and the order of ``G_dob``."""
    G = dob_form_block(design)
    real = exact_minimal_realization(G, design.realization.w_ref)
    A, B, C, D = real.to_float()
    (A, B, C, D), _ = balance(A, B, C, D)  # conditioning only; the loop is closed below
    cont = StateSpaceData(A, B, C, D, 0.0)
    d = discretize(cont, ts, method, prewarp)
    Bu, By = d.B[:, :2], d.B[:, 2:]
    Du, Dy = d.D[:, :2], d.D[:, 2:]
    M = np.linalg.inv(np.eye(2) - Du)
    Ad = d.A + Bu @ M @ d.C
    Bd = By + Bu @ M @ Dy
    Cu, Du_y = M @ d.C, M @ Dy
    # u = Cu x + Du_y y  ->  v = -u in the package's convention
    return StateSpaceData(Ad, Bd, -Cu, -Du_y, float(ts), design.inputs, design.outputs), real.order
