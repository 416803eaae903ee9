# `pre-commit install` once; then every commit runs what CI runs before the tests (.ci/run).
# The hooks use the project's own .venv (`make test` or `make lint` sets it up), so their versions are the ones CI uses.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check
        language: system
        types: [python]
      - id: mypy
        name: mypy (the library, as make lint runs it)
        entry: .venv/bin/mypy demotape robot recorder dataset trainer player lab
        language: system
        types: [python]
        pass_filenames: false
