# Commit hooks: `pre-commit install` once per clone (pre-commit, ruff and nbstripout come with
# the "dev" extra of environment.txt). The hooks run the tools of the active environment
# (language: system), so they use the versions pinned in environment.lock.txt and need no
# download. `pre-commit run --all-files` checks the whole tree.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi, jupyter]
        require_serial: true
      - id: ruff-format
        name: ruff format
        entry: ruff format --force-exclude
        language: system
        types_or: [python, pyi, jupyter]
        require_serial: true
      - id: nbstripout
        name: nbstripout (notebooks are committed without outputs)
        entry: nbstripout
        language: system
        files: \.ipynb$
