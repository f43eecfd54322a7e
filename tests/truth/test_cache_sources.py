"""The model caches' source hashes cover every hums_truth file the cached trims and linear models
are computed from (rigid/ and elastic/ import shared modules from the package level), so a
change to any of them invalidates the cache."""
import ast
from pathlib import Path

import pytest

import hums_truth
from hums_truth.elastic import hypotheses as elastic_hypotheses
from hums_truth.rigid import hypotheses as rigid_hypotheses

PACKAGE = Path(hums_truth.__file__).parent
# Imported by the model code but not computing anything cached: the trim controls' names and
# error (controls.py), the cache itself (cache.py), the BLAS thread count (elastic/threads.py).
NOT_MODEL = {PACKAGE / 'controls.py', PACKAGE / 'cache.py', PACKAGE / 'elastic' / 'threads.py'}


def _module_file(parts: list[str]) -> Path | None:
    path = PACKAGE.joinpath(*parts)
    if path.with_suffix('.py').is_file():
        return path.with_suffix('.py')
    if (path / '__init__.py').is_file():
        return path / '__init__.py'
    return None


def _imports(path: Path) -> set[Path]:
    """hums_truth files imported by `path` (relative or absolute, top level or in functions)."""
    here = list(path.parent.relative_to(PACKAGE).parts)
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, ast.ImportFrom):
            continue
        if node.level:
            base = here[:len(here) - (node.level - 1)] if node.level > 1 else here
        elif node.module and node.module.split('.')[0] == 'hums_truth':
            base = []
        else:
            continue
        module = (node.module or '').split('.')
        if not node.level:
            module = module[1:]
        parts = base + [m for m in module if m]
        target = _module_file(parts)
        if target is not None and target.name != '__init__.py':
            out.add(target)
        for alias in node.names:   # `from .. import aero`
            sub = _module_file(parts + [alias.name])
            if sub is not None and sub.suffix == '.py' and sub.name != '__init__.py':
                out.add(sub)
    return out


def _closure(roots) -> set[Path]:
    seen, todo = set(), list(roots)
    while todo:
        path = todo.pop()
        if path not in seen:
            seen.add(path)
            todo.extend(_imports(path))
    return seen


@pytest.mark.parametrize('module, roots', [
    (rigid_hypotheses, ['rigid/rotor.py', 'rigid/trim.py', 'linearize.py']),
    (elastic_hypotheses, ['elastic/hypotheses.py']),
], ids=['rigid', 'elastic'])
def test_source_hash_covers_the_model(module, roots):
    sources = {Path(p) for p in module._SOURCES}
    assert all(p.is_file() for p in sources)
    needed = _closure(PACKAGE / r for r in roots) - NOT_MODEL
    assert not needed - sources, f'model files missing from _SOURCES: {sorted(needed - sources)}'
    assert module._source_hash() != ''
