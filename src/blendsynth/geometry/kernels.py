"""The optional compiled kernels: one loader and one switch.

Four C extensions (``_bp_kernel.c``: belief propagation's message updates;
``_simplex_kernel.c``: the candidate sets' fits; ``_shape_kernel.c``: the
shapes' blends; ``_pyramid_kernel.c``: the skin textures' pyramid filters) compute what their numpy paths compute, bit for bit, faster.
They are optional in ``pyproject.toml``: a machine without a C compiler
installs the numpy path. ``get(name)`` is the module when it is built and the
switch is on, else None (the caller runs numpy).

The switch: ``BLENDSYNTH_KERNELS=0`` in the environment (or ``ENABLED =
False`` at run time, as the tests that compare both paths do) runs the numpy
path everywhere; the test command re-runs the tests marked ``kernels`` that way.
"""

from __future__ import annotations

import importlib
import os
import shutil
import sysconfig

#: each kernel and the package it is built into: the geometry's three here; a higher layer's
#: kernel is added by that layer (``register``: the images' pyramid filters, from ``images``), so
#: the geometry never names a layer above it
PACKAGES = {
    "_bp_kernel": "blendsynth.geometry",
    "_shape_kernel": "blendsynth.geometry",
    "_simplex_kernel": "blendsynth.geometry",
}
#: every kernel known (the geometry's, then each registered one)
NAMES: tuple[str, ...] = tuple(PACKAGES)


def register(name: str, package: str) -> None:
    """Make the kernel ``<package>.<name>`` known to the one loader and switch (a layer above the
    geometry calls it as it is imported)."""
    global NAMES
    PACKAGES[name] = package
    NAMES = tuple(PACKAGES)


#: False: the numpy path everywhere (the environment's BLENDSYNTH_KERNELS=0 at import).
ENABLED = os.environ.get("BLENDSYNTH_KERNELS", "1").strip().lower() not in ("0", "off", "false", "no", "numpy")

_loaded: dict[str, object] = {}


def built(name: str):
    """The compiled module ``<package>.<name>`` (``PACKAGES``) if the install built it, else None."""
    if name not in NAMES:
        raise ValueError(f"no kernel {name!r}; the kernels are {', '.join(NAMES)}")
    if name not in _loaded:
        try:
            _loaded[name] = importlib.import_module(f"{PACKAGES[name]}.{name}")
        except ImportError:  # built without a C compiler: the numpy path
            _loaded[name] = None
    return _loaded[name]


def get(name: str):
    """The kernel to use now: the built module when the switch is on, else None (numpy)."""
    return built(name) if ENABLED else None


def compiler_available() -> bool:
    """Whether this machine has the C compiler Python's extensions are built with (else the
    install could only make the numpy path, and "kernel is built" checks do not apply)."""
    cc = (sysconfig.get_config_var("CC") or "cc").split()[0]
    return shutil.which(cc) is not None or shutil.which("cc") is not None
