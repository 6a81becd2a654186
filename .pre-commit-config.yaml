# pre-commit hooks (docs/development.md#lint-format-and-the-pre-commit-hook): `pre-commit install`
# once per clone, then every `git commit` runs these on the files it commits.
# The ruff pin must satisfy pyproject.toml's `ruff` in the test extra (tests/test_pre_commit.py),
# so the hook and scripts/test.sh lint and format alike; ruff's own settings are in pyproject.toml.
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.8
    hooks:
      - id: ruff-check
      - id: ruff-format
  - repo: https://github.com/pre-commit/pre-commit-hooks
    rev: v6.0.0
    hooks:
      # The largest committed data file (a sample stage) is 900 KB; a larger one needs a reason
      # (and an entry in tests/test_committed_files.py's MADE) before it lands in every clone.
      - id: check-added-large-files
        args: [--maxkb=1024]
      - id: check-merge-conflict
      # Not on what scripts write as their libraries leave it: USD's layers end in a blank line,
      # bench/quality.py's record (json.dump) in none.
      - id: end-of-file-fixer
        exclude: \.usda$|^bench/results/
