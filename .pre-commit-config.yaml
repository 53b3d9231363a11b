# pre-commit hooks, all local: they run the tools of the project's .venv (`make setup`), so a
# commit is checked by the same pinned versions as CI, offline. Install once with
# `.venv/bin/pre-commit install`; run on everything with `.venv/bin/pre-commit run --all-files`.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff (lint, safe fixes)
        entry: .venv/bin/ruff check --fix --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff (format)
        entry: .venv/bin/ruff format --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy (softland_env)
        # the whole package at once (files = ["softland_env"] in pyproject.toml), not single files
        entry: .venv/bin/mypy
        language: system
        files: ^(softland_env/.*\.py|pyproject\.toml)$
        pass_filenames: false
      - id: lint-imports
        name: import-linter (layers softland > agents > baselines > softland_env)
        entry: .venv/bin/lint-imports
        language: system
        files: ^(softland|agents|baselines|softland_env)/.*\.py$|^pyproject\.toml$
        pass_filenames: false
