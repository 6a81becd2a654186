"""The fast tier's guard (a pytest plugin, registered by tests/conftest.py): a test not marked slow
that costs more than a second fails, so `pytest -m "not slow"` stays under a minute as tests are added.

What a test costs: the CPU of its setup, call and teardown, this process's (every thread's,
time.process_time) plus that of the subprocesses it waited for (getrusage(RUSAGE_CHILDREN): a CLI
test's command). A module- or session-scoped fixture is shared, so it is charged not to the test that
happens to set it up first but to that test's file: a file whose unmarked tests, with the shared
fixtures they set up, cost more than BLENDSYNTH_TEST_MODULE_LIMIT (8 s of CPU) fails at its last
test, naming its costliest fixtures (`pytest -m "not slow" tests/test_x.py` is then still quick).

CPU, not wall: the machine is shared and its load swings 3-5x; a busy machine stretches a test's
wall by as much but leaves the work it does nearly unchanged, so the CPU rule cannot flake on load.
CPU alone misses a test that waits (a sleep, a socket, a subprocess that sleeps), so the guard
also measures the test's idle time: wall - CPU - the time its threads sat runnable in the kernel's
run queue (/proc/self/task/*/schedstat's second field: the part of the wall that load adds). That
is what a sleep adds and load does not, so a test that spawns nothing fails once it is idle for
more than 2.5 s (and more than twice its CPU: a thread that ended took its
run-queue time with it). A subprocess's run-queue wait is in no record the parent can read, and
on a loaded 2-core machine a test that runs a few short commands (tests/test_env_script.py) shows
about 10x their CPU as idle; such a test fails only when its idle time is also over
CHILD_IDLE_RATIO times its CPU, which a command that sleeps (almost no CPU) is and a busy one is not.
A test that has to wait (watch, a server) is marked slow.

BLENDSYNTH_TEST_CPU_LIMIT, BLENDSYNTH_TEST_IDLE_LIMIT and BLENDSYNTH_TEST_MODULE_LIMIT (seconds) change the limits
(0: off), e.g. under coverage or a debugger.
"""

from __future__ import annotations

import os
import resource
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

IDLE_RATIO = 2.0  # in-process: the idle time is measured, load is not in it
CHILD_IDLE_RATIO = 20.0  # with subprocesses: their wait for a core is not measured


def cpu_seconds() -> float:
    """Seconds of CPU this process and its waited-for children have used."""
    return time.process_time() + children_seconds()


def run_queue_seconds() -> float:
    """Seconds this process's threads have waited runnable for a core; 0 where the kernel does not say."""
    total = 0.0
    for stat in Path("/proc/self/task").glob("*/schedstat"):
        try:
            total += int(stat.read_text().split()[1]) / 1e9
        except (OSError, IndexError, ValueError):  # a thread that ended meanwhile, or no schedstat
            pass
    return total


def children_seconds() -> float:
    """Seconds of CPU this process's waited-for children have used."""
    return sum(resource.getrusage(resource.RUSAGE_CHILDREN)[:2])


@dataclass
class Spent:
    """What the running test has cost so far."""

    cpu: float = 0.0
    wall: float = 0.0
    queued: float = 0.0
    children: float = 0.0  # of cpu, the subprocesses'
    shared: dict[str, float] = field(default_factory=dict)  # the module/session fixtures it set up: CPU

    @property
    def own(self) -> float:
        """The test's CPU without the shared fixtures it set up."""
        return self.cpu - sum(self.shared.values())

    @property
    def idle(self) -> float:
        return self.wall - self.cpu - self.queued


class FastTierGuard:
    """The guard's hooks, registered as a plugin: a session-scoped fixture's setup hook runs on the
    session's node, which does not see this directory's conftest hooks."""

    def __init__(self, cpu_limit: float, idle_limit: float, module_limit: float):
        self.cpu_limit = cpu_limit
        self.idle_limit = idle_limit
        self.module_limit = module_limit
        self.spent = Spent()
        self.module = Spent()  # the running file's unmarked tests so far
        self.module_path: object = None
        self.last_of_module = False  # the running test is its file's last
        self.passed = True  # the running test's earlier phases passed (one failure is enough)

    def _counted(self):
        """The body of a phase's hook wrapper: the phase's CPU, wall and run-queue wait added to the test's."""
        cpu, wall, queued, children = cpu_seconds(), time.perf_counter(), run_queue_seconds(), children_seconds()
        try:
            return (yield)
        finally:
            self.spent.children += children_seconds() - children
            self.spent.cpu += cpu_seconds() - cpu
            self.spent.wall += time.perf_counter() - wall
            self.spent.queued += run_queue_seconds() - queued

    @pytest.hookimpl(wrapper=True)
    def pytest_runtest_setup(self, item):
        self.spent, self.passed = Spent(), True
        if item.path != self.module_path:
            self.module, self.module_path = Spent(), item.path
        return (yield from self._counted())

    @pytest.hookimpl(wrapper=True)
    def pytest_runtest_call(self, item):
        return (yield from self._counted())

    @pytest.hookimpl(wrapper=True)
    def pytest_runtest_teardown(self, item, nextitem):
        self.last_of_module = nextitem is None or nextitem.path != item.path
        return (yield from self._counted())

    @pytest.hookimpl(wrapper=True)
    def pytest_fixture_setup(self, fixturedef, request):
        if fixturedef.scope == "function":
            return (yield)
        start = cpu_seconds()
        try:
            return (yield)
        finally:
            self.spent.shared[fixturedef.argname] = cpu_seconds() - start

    def verdict(self, item) -> str | None:
        """Why the test is too slow for the fast tier, or None."""
        spent, cpu_limit, idle_limit = self.spent, self.cpu_limit, self.idle_limit
        if 0 < cpu_limit < spent.own:
            return (
                f"{item.nodeid} took {spent.own:.2f} s of CPU (its setup, call and teardown, with its subprocesses), "
                f"over the fast tier's {cpu_limit:g} s (tests/fast_tier_guard.py)."
            )
        ratio = CHILD_IDLE_RATIO if spent.children > 0 else IDLE_RATIO
        if 0 < idle_limit < spent.idle and spent.idle > ratio * spent.cpu:
            return (
                f"{item.nodeid} waited {spent.idle:.2f} s doing nothing (wall {spent.wall:.2f} s, CPU {spent.cpu:.2f} s, "
                f"waiting for a core {spent.queued:.2f} s): a sleep, a socket or a subprocess, over the fast tier's "
                f"{idle_limit:g} s of waiting (tests/fast_tier_guard.py)."
            )
        return None

    def module_verdict(self, item) -> str | None:
        """Why the test's file, once its last test ran, is too slow for the fast tier, or None."""
        module = self.module
        if not self.last_of_module or not 0 < self.module_limit < module.cpu:
            return None
        costliest = sorted(module.shared.items(), key=lambda kv: -kv[1])[:3]
        shared = ", ".join(f"{name} {s:.2f} s" for name, s in costliest if s >= 0.05)
        return (
            f"{item.path.name}'s unmarked tests took {module.cpu:.2f} s of CPU together"
            + (f" (with the shared fixtures they set up: {shared})" if shared else "")
            + f", over the fast tier's {self.module_limit:g} s for a file (tests/fast_tier_guard.py)."
        )

    def _add_to_module(self):
        self.module.cpu += self.spent.cpu
        self.module.shared.update(self.spent.shared)

    @pytest.hookimpl(wrapper=True)
    def pytest_runtest_makereport(self, item, call):
        report = yield
        # judged after the call (the test fails) and again after the teardown (an error at its teardown)
        unmarked = item.get_closest_marker("slow") is None
        judged = call.when != "setup" and self.passed and unmarked
        why = self.verdict(item) if judged else None
        if call.when == "teardown" and unmarked:
            self._add_to_module()
            why = why or self.module_verdict(item)
        self.passed = self.passed and not report.failed and why is None
        if why is not None:
            report.outcome = "failed"
            report.longrepr = (
                why + " Make it faster (a smaller case, a shared fixture, no waiting) or mark it "
                '`@pytest.mark.slow  # <what takes the time>` so `pytest -m "not slow"` leaves it out.'
            )
        return report


def pytest_configure(config):
    limits = (
        float(os.environ.get(f"BLENDSYNTH_TEST_{what}_LIMIT", default))
        for what, default in (("CPU", "1.0"), ("IDLE", "2.5"), ("MODULE", "8.0"))
    )
    config.pluginmanager.register(FastTierGuard(*limits), "blendsynth-fast-tier-guard")
