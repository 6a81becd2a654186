"""The fast tier's guard (tests/fast_tier_guard.py) fails an unmarked test however it spends its time:
in its call, its teardown, a shared fixture it sets up, a subprocess, or waiting. The guard runs on
small test files through pytester, with limits of 0.1 s of CPU a test, 0.3 s a file and 0.3 s of waiting, so each case is quick."""

from __future__ import annotations

import pytest

HEADER = """
import subprocess, sys, time
import pytest

def burn(seconds=0.15):
    end = time.process_time() + seconds
    while time.process_time() < end:
        pass
"""


@pytest.fixture
def guarded(pytester, monkeypatch):
    """Runs a test file's body under the guard, returns the outcomes and the output."""
    monkeypatch.setenv("BLENDSYNTH_TEST_CPU_LIMIT", "0.1")
    monkeypatch.setenv("BLENDSYNTH_TEST_IDLE_LIMIT", "0.3")
    pytester.makeconftest('pytest_plugins = ["fast_tier_guard"]\n')
    pytester.makeini("[pytest]\nmarkers =\n    slow: over the fast tier's limits\n")

    def run(body, module_limit="0.3"):
        monkeypatch.setenv("BLENDSYNTH_TEST_MODULE_LIMIT", module_limit)
        pytester.makepyfile(test_case=HEADER + body)
        result = pytester.runpytest("-p", "no:cacheprovider")
        return result.parseoutcomes(), result.stdout.str()

    return run


def test_a_test_that_burns_cpu_in_its_call_fails_unless_marked_slow(guarded):
    outcomes, out = guarded("def test_busy():\n    burn()\n\n@pytest.mark.slow\ndef test_marked():\n    burn()\n")
    assert outcomes == {"failed": 1, "passed": 1}, out
    assert "test_busy took" in out and "of CPU" in out and "@pytest.mark.slow" in out


def test_a_test_whose_teardown_burns_cpu_fails(guarded):
    body = "@pytest.fixture\ndef heavy():\n    yield\n    burn()\n\ndef test_cheap(heavy):\n    pass\n"
    outcomes, out = guarded(body)
    assert outcomes == {"passed": 1, "errors": 1}, out
    assert "test_cheap took" in out


def test_a_shared_fixture_is_charged_to_its_file_which_fails_naming_it(guarded):
    body = (
        '@pytest.fixture(scope="session")\ndef costly():\n    burn(0.4)\n\n'
        '@pytest.fixture(scope="module")\ndef outer(costly):\n    return 1\n\n'
        "def test_first(outer):\n    pass\n\ndef test_second(outer):\n    pass\n"
    )
    outcomes, out = guarded(body)
    assert outcomes == {"passed": 2, "errors": 1}, out  # neither test is over, the file is
    assert "ERROR at teardown of test_second" in out
    assert "test_case.py's unmarked tests took" in out and "the shared fixtures they set up: costly" in out


def test_a_file_of_cheap_tests_under_its_budget_passes(guarded):
    outcomes, out = guarded("def test_one():\n    burn(0.05)\n\ndef test_two():\n    burn(0.05)\n")
    assert outcomes == {"passed": 2}, out


def test_a_subprocess_the_test_waited_for_is_counted(guarded):
    child = "import time\\nend = time.process_time() + 0.3\\nwhile time.process_time() < end: pass"
    body = f"def test_child():\n    subprocess.run([sys.executable, '-c', '{child}'], check=True)\n"
    outcomes, out = guarded(body, module_limit="5")  # (the file's limit: not this case)
    assert outcomes == {"failed": 1}, out
    assert "test_child took" in out and "with its subprocesses" in out


def test_a_test_that_sleeps_fails_as_waiting(guarded):
    outcomes, out = guarded("def test_sleepy():\n    time.sleep(0.5)\n\ndef test_quick():\n    pass\n")
    assert outcomes == {"failed": 1, "passed": 1}, out
    assert "test_sleepy waited" in out and "doing nothing" in out


def test_a_subprocess_that_sleeps_fails_as_waiting(guarded):
    outcomes, out = guarded("def test_waits_for_a_child():\n    subprocess.run(['sleep', '0.5'], check=True)\n")
    assert outcomes == {"failed": 1}, out
    assert "test_waits_for_a_child waited" in out
