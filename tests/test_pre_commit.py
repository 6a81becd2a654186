"""The pre-commit hooks (.pre-commit-config.yaml) run the ruff the test command allows, and a large-file check."""

from __future__ import annotations

import tomllib
from pathlib import Path

import yaml
from packaging.requirements import Requirement
from packaging.version import Version
from test_committed_files import tracked_files

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / ".pre-commit-config.yaml"
RUFF_HOOKS = "https://github.com/astral-sh/ruff-pre-commit"
GENERAL_HOOKS = "https://github.com/pre-commit/pre-commit-hooks"


def hooks_config() -> dict[str, dict]:
    """The config's repositories by URL, each with its `rev` and its hooks by id."""
    config = yaml.safe_load(CONFIG.read_text(encoding="utf-8"))
    return {repo["repo"]: {"rev": repo["rev"], "hooks": {hook["id"]: hook for hook in repo["hooks"]}} for repo in config["repos"]}


def extra_requirement(name: str) -> Requirement:
    """The requirement on `name` in pyproject.toml's `test` extra."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    found = [Requirement(spec) for spec in project["optional-dependencies"]["test"] if Requirement(spec).name == name]
    assert len(found) == 1, f"pyproject.toml's test extra should require {name} once, found {found}"
    return found[0]


def test_the_config_lints_and_formats_with_ruff_and_checks_large_files_and_merge_markers():
    repos = hooks_config()
    assert set(repos[RUFF_HOOKS]["hooks"]) == {"ruff-check", "ruff-format"}
    assert {"check-added-large-files", "check-merge-conflict", "end-of-file-fixer"} <= set(repos[GENERAL_HOOKS]["hooks"])


def test_the_hooks_ruff_is_a_version_the_test_extra_allows():
    rev = hooks_config()[RUFF_HOOKS]["rev"]
    assert rev.startswith("v"), f"ruff-pre-commit's tags are v<ruff version>, got {rev}"
    requirement = extra_requirement("ruff")
    assert requirement.specifier.contains(Version(rev[1:])), (
        f"the hook pins ruff {rev[1:]}, pyproject.toml's test extra asks for {requirement}"
    )


def test_every_committed_file_is_under_the_large_file_limit():
    """The limit is above every file already committed, so `pre-commit run --all-files` passes."""
    args = hooks_config()[GENERAL_HOOKS]["hooks"]["check-added-large-files"].get("args", [])
    limits = [int(arg.split("=", 1)[1]) for arg in args if arg.startswith("--maxkb=")]
    assert len(limits) == 1, f"check-added-large-files should set --maxkb once, has {args}"
    sizes = {path: (ROOT / path).stat().st_size for path in tracked_files()}
    assert sizes["sample_stages/Ada.usdc"] > 0
    assert [path for path, size in sizes.items() if size > limits[0] * 1024] == []
