"""Where the benchmarks find the tests' fixture generators (``tests/procedural.py``, not part of
the package): ``import _fixtures`` first, then ``from procedural import ...``."""

import os
import sys

TESTS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tests")
if TESTS not in sys.path:
    sys.path.append(TESTS)
