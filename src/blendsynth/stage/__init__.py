"""The USD edge of blendsynth: the only package that imports ``pxr``.

Importing it (anything that reads or writes stages does: the command line, ``Session``,
the pipeline hooks, the pyblish plugins) registers blendsynth's schema plugin and its
UsdValidation checks first, so a stage opened afterwards lists the schemas; ``import
blendsynth`` alone (the numerics) never loads USD.

Every pxr module the package uses is imported here, with a Ctrl-C held until they all
are: USD's module set-up (``Tf_PyPostProcessModule``) swallows a KeyboardInterrupt raised
inside it, with a warning, and the command ran on to the end.
"""

import contextlib
import signal
import threading


@contextlib.contextmanager
def _sigint_held():
    """SIGINT recorded, not raised, within the block; raised (KeyboardInterrupt) once it ends.
    Only where Python's own handler is in place (a host's handler is left alone)."""
    main = threading.current_thread() is threading.main_thread()
    if not main or signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield
        return
    came = []
    signal.signal(signal.SIGINT, lambda signum, frame: came.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if came:
        raise KeyboardInterrupt


with _sigint_held():
    from pxr import Gf, Kind, Pcp, Plug, Sdf, Tf, Usd, UsdGeom, UsdShade, UsdSkel, UsdValidation, Vt  # noqa: F401

    from .schema import register_schemas
    from .validate import register_validators

    SCHEMAS_REGISTERED = register_schemas()  # before any stage is opened
    register_validators()  # (here, not in schema: validate reads recipes, which use the schema)
