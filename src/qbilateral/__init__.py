"""qbilateral: two-channel bilateral control through the complementary-sensitivity (Q)
parameterization.

Subpackages: :mod:`qbilateral.design` (exact synthesis, realization, discretization),
:mod:`qbilateral.analysis` (closed-loop maps, stability, frequency responses),
:mod:`qbilateral.sim` (the closed loop in the C core), :mod:`qbilateral.device` (device
models), :mod:`qbilateral.sweep` (sweeps and tuning), :mod:`qbilateral.codegen` (C export).

``import qbilateral`` is light: numpy, scipy, python-flint, python-control and matplotlib are
imported when a name that needs them is first used (``qbilateral.design``,
``qbilateral.sim.simulate``, ...), not before.  Every public name is the object of the
module that defines it (``qbilateral.design`` is :func:`qbilateral.design.presets.design`),
resolved on first access (PEP 562).
"""

import importlib
import sys
import types
from typing import TYPE_CHECKING

__version__ = "0.1.0"


class _LazyPackage(types.ModuleType):
    """The module type of a package made by :func:`_lazy_exports`.

    The import system binds every newly loaded submodule as an attribute of its package,
    ``setattr(package, "core", <module qbilateral.sim.core>)``, right after the submodule
    ran.  That moment is used here to bind the package's public names that the submodule
    defines, as ``from .core import simulate, ...`` at the package's top would have bound
    them: to the submodule's own objects, before anyone could replace them (a test's
    monkeypatch of ``qbilateral.sim.core.simulate`` does not leak into
    ``qbilateral.sim.simulate``).

    Where a public name is also the name of a submodule (the function
    ``qbilateral.analysis.analyze`` of ``qbilateral/analysis/analyze.py``, the function
    ``qbilateral.design`` of the subpackage ``qbilateral/design/``), the submodule itself is
    not bound: the name keeps resolving to its object in whichever order the modules are
    imported, and the submodule stays importable by its dotted name (sys.modules).
    """

    def __setattr__(self, name, value):
        exports = self.__dict__.get("_EXPORTS", {})
        if isinstance(value, types.ModuleType) and value.__name__ == f"{self.__name__}.{name}":
            for public, where in exports.items():
                if where == name and public in value.__dict__:  # a lazy subpackage's names wait
                    self.__dict__[public] = value.__dict__[public]
            if name in exports:
                return
        super().__setattr__(name, value)


def _lazy_exports(package: str, exports: dict):
    """PEP 562 ``__getattr__`` and ``__dir__`` for ``package`` (a name in sys.modules).

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    exports : dict
        Public name -> the submodule that defines it, relative to ``package``
        (``"presets"`` for ``package.presets``).  The first access of a name imports its
        submodule, which binds all the submodule's public names (:class:`_LazyPackage`);
        later accesses are plain attribute lookups.

    Returns
    -------
    (__getattr__, __dir__) to bind at the package's top level, before any submodule is
    imported.  The package's module type becomes :class:`_LazyPackage`.
    """
    module = sys.modules[package]
    module._EXPORTS = exports
    module.__class__ = _LazyPackage

    def __getattr__(name):
        where = exports.get(name)
        if where is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        sub = importlib.import_module(f"{package}.{where}")  # binds the name when it loads sub
        if name not in module.__dict__:  # sub is a lazy subpackage, or was imported already
            module.__dict__[name] = getattr(sub, name)
        return module.__dict__[name]

    def __dir__():
        return sorted(set(module.__dict__) | set(exports))

    return __getattr__, __dir__


from ._errors import ParameterError  # noqa: E402  (light: the standard library only)

_EXPORTS = {
    "PRESETS": "design",
    "ControllerDesign": "design",
    "DesignParameters": "design",
    "design": "design",
}
__all__ = ["ParameterError", *_EXPORTS, "__version__"]
__getattr__, __dir__ = _lazy_exports(__name__, _EXPORTS)

# The light subpackages, imported now so that ``qbilateral.sim`` etc. are there after
# ``import qbilateral`` (as attributes; their names cost nothing until used).  codegen is
# not among them: its package imports the exporter.
for _sub in ("design", "analysis", "sim", "device", "sweep", "schemas", "experiments"):
    importlib.import_module(f"{__name__}.{_sub}")
del _sub

if TYPE_CHECKING:  # what static checkers see; at run time __getattr__ above resolves them
    from .design import PRESETS, ControllerDesign, DesignParameters, design
