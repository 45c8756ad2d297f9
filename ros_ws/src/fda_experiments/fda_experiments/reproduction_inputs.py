"""What the reproduction report was generated from, as one digest.

``docs/reproduction.md`` records :func:`inputs_digest` of the files its runs read and execute:

- the Python modules of ``ros_ws/src`` that ``fda_experiments.reproduce`` imports, directly or
  through other modules of the project, function-level imports included (found by reading the
  sources, not by importing them, so the set is the same in the writer and in a test);
- the claims files the report's rows and criteria are read from
  (``fda_experiments/claims/*.yaml``);
- every scenario file (``scenarios/*.yaml``) and bank file (``scenarios/banks/*.yaml``);
- the off-line NN model files (``fda_core/networks/*.json``).

``tests/fda_experiments/test_reproduction_current.py`` recomputes the digest without running
anything and fails when it differs from the recorded one: a change to any of these files since
the report was written makes it stale, whoever changed what.
"""
from __future__ import annotations

import ast
import hashlib
import pathlib
import re

PACKAGES = ('fda_core', 'fda_ros', 'fda_plant', 'fda_diagnosis', 'fda_regulator', 'fda_bringup',
            'fda_experiments')
ENTRY = 'fda_experiments.reproduce'
DATA = ('ros_ws/src/fda_experiments/fda_experiments/claims/*.yaml', 'scenarios/*.yaml',
        'scenarios/banks/*.yaml', 'ros_ws/src/fda_core/fda_core/networks/*.json')
RECORD = re.compile(r'inputs sha256 `([0-9a-f]{64})`')  # how the report states it


def _module_file(src: pathlib.Path, module: str) -> pathlib.Path | None:
    """The source file of ``module`` (a package's ``__init__.py``), or None if not ours."""
    parts = module.split('.')
    if parts[0] not in PACKAGES:
        return None
    base = src.joinpath(parts[0], *parts)
    for path in (base.with_suffix('.py'), base / '__init__.py'):
        if path.is_file():
            return path
    return None


def _imported(path: pathlib.Path, module: str) -> set[str]:
    """Every module ``path`` (the file of ``module``) names in an import statement."""
    package = module if path.name == '__init__.py' else module.rpartition('.')[0]
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = package.split('.')[:len(package.split('.')) - node.level + 1]
                base = '.'.join(anchor + ([node.module] if node.module else []))
            else:
                base = node.module or ''
            names.add(base)
            names.update(f'{base}.{alias.name}' for alias in node.names)  # submodules
    # a dotted module also runs its parent packages' __init__
    return {'.'.join(n.split('.')[:i]) for n in names for i in range(1, n.count('.') + 2)}


def source_files(root: pathlib.Path, entry: str = ENTRY) -> list[pathlib.Path]:
    """The project modules ``entry`` reaches through import statements, ``entry`` included."""
    src = root / 'ros_ws' / 'src'
    seen, todo, files = set(), [entry], set()
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        seen.add(module)
        path = _module_file(src, module)
        if path is None:
            continue
        files.add(path)
        todo.extend(_imported(path, module) - seen)
    return sorted(files)


def input_files(root: pathlib.Path) -> list[pathlib.Path]:
    """Every file the digest covers, sorted by path."""
    data = {p for pattern in DATA for p in root.glob(pattern) if p.is_file()}
    return sorted(set(source_files(root)) | data, key=lambda p: p.relative_to(root).as_posix())


def inputs_digest(root: str | pathlib.Path) -> tuple[str, int]:
    """SHA-256 over the inputs' repository paths and contents, and the number of files."""
    root = pathlib.Path(root).resolve()
    files = input_files(root)
    digest = hashlib.sha256()
    for path in files:
        digest.update(path.relative_to(root).as_posix().encode() + b'\0')
        digest.update(hashlib.sha256(path.read_bytes()).hexdigest().encode() + b'\n')
    return digest.hexdigest(), len(files)


def recorded_digest(report_text: str) -> str | None:
    """The digest a report states, or None (a report written before reports recorded one)."""
    match = RECORD.search(report_text)
    return match.group(1) if match else None
