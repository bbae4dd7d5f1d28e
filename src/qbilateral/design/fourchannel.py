"""The conventional four-channel DOB/RFOB bilateral controller of (5)-(6), folded into one
LTI map from the encoder positions to the torque commands.

Equations (Ohnishi-school observer forms, docs/paper-values.md: Four-channel baseline), for side i in {m, s}:

    v_i    = g_pd s / (s + g_pd) th_i                                  pseudo-derivative
    dhat_i = g_d/(s + g_d) (tau_i + J_in g_d v_i) - J_in g_d v_i          DOB
    rhat_i = g_r/(s + g_r) (tau_i + J_in g_r v_i - B_in v_i) - J_in g_r v_i   RFOB
    th_e   = th_s - th_m,   tau_e = rhat_m + rhat_s
    tau_m  = J_mn/2 (Kp th_e + Kd (v_s - v_m) - Kf tau_e) + dhat_m
    tau_s  = J_sn/2 (-Kp th_e - Kd (v_s - v_m) - Kf tau_e) + dhat_s

The observers are driven by the controller's own torque commands ``tau``, so the equations
are implicit in ``tau``; they are linear, and solving them exactly gives
``tau = K(s) [th_m, th_s]``.  In this package's sign convention ``u = -C y``, so ``C = -K``.
The Coulomb-friction term of the RFOB is nonlinear and is left to the simulation's
feed-forward; the LTI fold keeps its viscous part ``B_in v_i``.
"""

from __future__ import annotations

from dataclasses import dataclass

from .._errors import check_quantity
from . import _rational as R
from ._qs import RationalMatrix
from .plants import Actuator

__all__ = ["FourChannelGains", "four_channel_controller", "four_channel_parts", "four_channel_side", "SIDE_INPUTS", "SIDE_OUTPUTS"]


@dataclass(frozen=True)
class FourChannelGains:
    """Gains of (5)-(6) with the paper's values as defaults.

    Attributes
    ----------
    kp : position gain Kp [1/s^2], paper 7000.
    kd : velocity gain Kd [1/s], paper 300.
    kf : force gain Kf [rad/(N m s^2) / (kg m^2)^-1, i.e. 1/(kg m^2)], paper 5000.
    w_dob : DOB cutoff [rad/s], paper 700.
    w_rfob : RFOB cutoff [rad/s], paper 700 (300 for evaluation in case 2).
    g_pd : pseudo-derivative cutoff [rad/s].  The paper does not state it; 2000 rad/s lies
        between the observer bandwidth (700 rad/s) and the Nyquist frequency at 200 us
        (15 708 rad/s), in the 1-3 krad/s range usual in this line of work.
    """

    kp: float = 7000.0
    kd: float = 300.0
    kf: float = 5000.0
    w_dob: float = 700.0
    w_rfob: float = 700.0
    g_pd: float = 2000.0

    def __post_init__(self):
        # bounds: qbilateral._errors.QUANTITIES (the same as DesignParameters')
        for name, kind in (("kp", "gain_kp"), ("kd", "gain_kd"), ("kf", "gain_kf"),
                           ("w_dob", "frequency"), ("w_rfob", "frequency"), ("g_pd", "frequency")):  # fmt: skip
            object.__setattr__(self, name, check_quantity(name, getattr(self, name), kind))


def four_channel_parts(master: Actuator, slave: Actuator, gains: FourChannelGains):
    """The linear equations ``tau = M_tau tau + M_th th`` of (5)-(6) (both 2x2 over Q(s)).

    Returned separately so that tests can check the fold against the equations.
    """
    s = R.S
    F0 = R.FIELD(0)
    gpd, gd, gr = R.const(gains.g_pd), R.const(gains.w_dob), R.const(gains.w_rfob)
    kp, kd, kf = R.const(gains.kp), R.const(gains.kd), R.const(gains.kf)
    Ld, Lr = gd / (s + gd), gr / (s + gr)
    V = gpd * s / (s + gpd)  # th -> v
    J = [R.const(master.inertia), R.const(slave.inertia)]
    B = [R.const(master.damping), R.const(slave.damping)]
    # dhat_i = Ld tau_i + dth_i th_i ; rhat_i = Lr tau_i + rth_i th_i
    dth = [(Ld - 1) * J[i] * gd * V for i in range(2)]
    rth = [(Lr * (J[i] * gr - B[i]) - J[i] * gr) * V for i in range(2)]
    # position part e = Kp th_e + Kd (v_s - v_m) = (kp + kd V)(th_s - th_m)
    kpos = kp + kd * V
    sign = [1, -1]  # tau_m gets +e, tau_s gets -e
    M_tau = [[F0, F0], [F0, F0]]
    M_th = [[F0, F0], [F0, F0]]
    for i in range(2):
        half = J[i] / 2
        M_tau[i][i] += Ld
        M_th[i][i] += dth[i]
        M_th[i][0] += half * sign[i] * (-kpos)
        M_th[i][1] += half * sign[i] * kpos
        for j in range(2):  # -Kf tau_e = -Kf (rhat_m + rhat_s)
            M_tau[i][j] += -half * kf * Lr
            M_th[i][j] += -half * kf * rth[j]
    return R.matrix(M_tau), R.matrix(M_th)


def four_channel_controller(master: Actuator, slave: Actuator, gains: FourChannelGains) -> RationalMatrix:
    """``C`` (2x2, inputs ``[th_m, th_s]``) with ``[tau_m, tau_s] = -C [th_m, th_s]``."""
    M_tau, M_th = four_channel_parts(master, slave, gains)
    K = R.inverse(R.eye(2) - M_tau, "I - M_tau (4ch observer loop)") * M_th
    return -K


#: Inputs and outputs of :func:`four_channel_side` (``rhat`` is the RFOB's force estimate).
SIDE_INPUTS = ("th_local", "th_remote", "rhat_remote")
SIDE_OUTPUTS = ("tau_local", "rhat_local")


def four_channel_side(side: str, master: Actuator, slave: Actuator, gains: FourChannelGains) -> RationalMatrix:
    """The local controller of ONE side of the distributed 4ch teleoperator of (5)-(6).

    ``K`` (2x3 over Q(s)) with ``[tau_l, rhat_l] = K [th_l, th_r, rhat_r]`` (not negated:
    these are the actual torque command and force estimate).  ``side`` is ``"master"`` or
    ``"slave"``; ``l`` is that side, ``r`` the other one.  The local DOB, RFOB and
    pseudo-derivative are those of :func:`four_channel_parts`, driven by the local torque
    command; the remote side's force estimate ``rhat_r`` is an input (what the peer
    transmits) instead of being computed from a model of the remote side, and ``v_r`` is the
    pseudo-derivative of the received remote position.  With ``th_e = th_s - th_m`` both
    rows of (5)-(6) take the same form for either side:

        tau_l = J_ln/2 (Kp (th_r - th_l) + Kd (v_r - v_l) - Kf (rhat_l + rhat_r)) + dhat_l

    Interconnecting the two sides without delay (each one's ``rhat_l`` is the other's
    ``rhat_r``, positions exchanged) gives :func:`four_channel_controller` (as ``-C``).
    """
    if side not in ("master", "slave"):
        from .._errors import ParameterError

        raise ParameterError("side", side, "master or slave")
    act = master if side == "master" else slave
    s = R.S
    gpd, gd, gr = R.const(gains.g_pd), R.const(gains.w_dob), R.const(gains.w_rfob)
    kp, kd, kf = R.const(gains.kp), R.const(gains.kd), R.const(gains.kf)
    Ld, Lr = gd / (s + gd), gr / (s + gr)
    V = gpd * s / (s + gpd)
    J, B = R.const(act.inertia), R.const(act.damping)
    dth = (Ld - 1) * J * gd * V  # dhat_l = Ld tau_l + dth th_l
    rth = (Lr * (J * gr - B) - J * gr) * V  # rhat_l = Lr tau_l + rth th_l
    kpos = kp + kd * V
    half = J / 2
    # tau_l = Ld tau_l + dth th_l + half (kpos (th_r - th_l) - kf (Lr tau_l + rth th_l) - kf rhat_r)
    den = 1 - Ld + half * kf * Lr
    if den == R.FIELD(0):  # cannot happen for positive cutoffs; kept as a named error
        from .._errors import ParameterError

        raise ParameterError("4ch side observer loop", "singular", "1 - Ld + J/2 Kf Lr != 0")
    tau = [(dth - half * kpos - half * kf * rth) / den, half * kpos / den, -half * kf / den]
    rhat = [Lr * tau[0] + rth, Lr * tau[1], Lr * tau[2]]
    return R.matrix([tau, rhat])
