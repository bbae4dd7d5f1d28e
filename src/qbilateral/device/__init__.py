"""Device descriptions: one side's linear model and a master/slave pair (docs/device-schema.md).

The same ``[plant.master]``/``[plant.slave]`` tables the scenario files use for the true
plant describe a device, so one file serves as the nominal plant of a design and as the
true plant of a simulation.  ``model`` picks the side's model:

- ``"rigid"`` (default): ``J th'' + B th' = tau + tau_ext`` (:class:`RigidSide`);
- ``"two-inertia"``: motor and load joined by a compliant shaft (:class:`TwoInertiaSide`);
- ``"lti"``: any linear state space with the named ports (:class:`LtiSide`).

Every side has inputs ``[tau, tau_ext]`` (motor torque, external torque at the contact
point [N m]) and outputs ``[th_enc, th_contact, om_contact, acc]`` [rad, rad, rad/s,
rad/s^2], an exact transfer matrix over Q(s), a float ``state_space()`` and a
``control.StateSpace`` (:meth:`DeviceSide.to_control`).

Examples
--------
>>> from qbilateral.device import side_from_table
>>> side = side_from_table({"model": "two-inertia", "inertia": 1e-4, "damping": 0,
...     "load_inertia": 1e-4, "load_damping": 0, "stiffness": 1.0, "shaft_damping": 0,
...     "encoder_at": "motor", "accelerometer_at": "load"}, "plant.slave")
>>> side.position_tf()              # tau -> th_enc [rad/(N m)], exact
(10000*s**2 + 100000000)/(s**4 + 20000*s**2)
>>> side.divided_plant()
Traceback (most recent call last):
...
qbilateral._errors.ParameterError: plant.slave.accelerometer_at must be 'motor' (= encoder_at) for the divided plant: P1 is the torque to the acceleration at the encoder's point and P2 = 1/s^2 integrates it into the encoder's angle, got 'load'

The names are imported from their modules on first use (the exact models need python-flint and numpy):
``import qbilateral.device`` itself costs nothing.
"""

from typing import TYPE_CHECKING

from .. import _lazy_exports

_EXPORTS = {
    "INPUTS": "sides",
    "OUTPUTS": "sides",
    "PLACEMENTS": "sides",
    "MAX_STATES": "sides",
    "MODELS": "tables",
    "Device": "sides",
    "DeviceSide": "sides",
    "RigidSide": "sides",
    "TwoInertiaSide": "sides",
    "LtiSide": "sides",
    "side_from_table": "tables",
    "device_from_table": "tables",
    "load_device": "tables",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = _lazy_exports(__name__, _EXPORTS)

if TYPE_CHECKING:  # what static checkers see; at run time __getattr__ imports on first use
    from .sides import (
        INPUTS,
        MAX_STATES,
        OUTPUTS,
        PLACEMENTS,
        Device,
        DeviceSide,
        LtiSide,
        RigidSide,
        TwoInertiaSide,
    )
    from .tables import MODELS, device_from_table, load_device, side_from_table
