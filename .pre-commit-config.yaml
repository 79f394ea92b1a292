# pre-commit install   (once per checkout; pip install -e ".[test]" brings ruff and pre-commit)
# The hooks run the ruff and mypy of your environment (pinned in pyproject.toml's test extra), so they
# need no download and agree with .ci/run, which runs the same three commands first.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format
        entry: ruff format --force-exclude
        language: system
        types_or: [python, pyi]
      # the type check of the public API: the files of pyproject.toml's [tool.mypy], whichever
      # Python file changed (a change elsewhere can break the types they import)
      - id: mypy
        name: mypy
        entry: mypy
        language: system
        types_or: [python, pyi]
        pass_filenames: false
