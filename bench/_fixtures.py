"""Where the benchmarks find the tests' fixture generators (``tests/procedural.py``, not part of
the package): ``import _fixtures`` first, then ``from procedural import ...``. The file is loaded
by its path and registered as the module ``procedural``: nothing is added to ``sys.path``, so
``blendsynth`` is always the installed package, as a user imports it."""

import importlib.util
import os
import sys

PROCEDURAL = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tests", "procedural.py")
if "procedural" not in sys.modules:
    _spec = importlib.util.spec_from_file_location("procedural", PROCEDURAL)
    _module = importlib.util.module_from_spec(_spec)
    sys.modules["procedural"] = _module
    _spec.loader.exec_module(_module)
