# Local hooks only: each runs a tool already installed in .venv by setup.sh (the test extra), so
# pre-commit fetches no hook repository. Enable with: pip install pre-commit && pre-commit install
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check
        language: system
        types_or: [python, pyi]
      - id: pyright
        name: pyright (basic mode, stc_mj; see [tool.pyright] in pyproject.toml)
        entry: .venv/bin/pyright
        language: system
        types_or: [python, pyi]
        pass_filenames: false
