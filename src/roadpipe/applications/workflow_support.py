"""Rerun triggers for the workflow: a hash of the roadpipe source a rule's script imports.

Snakemake reruns a rule when its script changes but not when a module the script imports
does. ``workflow/rules/common.smk`` passes :func:`code_hash` of each rule's script as a
``params: code=`` (params are a rerun trigger), so editing any module in the script's import
closure reruns the rule. The closure is derived from the source with :mod:`ast`, never listed
by hand. Standard library only: this runs while Snakemake parses the workflow.
"""
import ast
import functools
import hashlib
from pathlib import Path

__all__ = ["import_closure", "code_hash"]

PACKAGE = "roadpipe"


def _module_file(package_dir, name):
    """The source file of module `name` (dotted, e.g. ``roadpipe.io``), or None if it is not
    a module of the package (an attribute such as ``roadpipe.__version__``)."""
    parts = name.split(".")
    if parts[0] != PACKAGE:
        return None
    base = package_dir.joinpath(*parts[1:])
    for path in (base.with_suffix(".py") if len(parts) > 1 else None, base / "__init__.py"):
        if path is not None and path.is_file():
            return path
    return None


def _package_of(package_dir, path):
    """Dotted name of the package that holds `path` (for relative imports)."""
    rel = path.relative_to(package_dir).parent.parts
    return ".".join((PACKAGE, *rel))


def _imported_names(tree, package):
    """Dotted names a module's source imports, at module level and inside functions: for
    ``from a import b`` both ``a`` and ``a.b`` (b may be a submodule). `package` resolves
    relative imports (None for a script outside the package)."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                if package is None:
                    continue
                up = package.split(".")
                base = up[: len(up) - node.level + 1]
                if not base:
                    continue
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module
            yield module
            for alias in node.names:
                yield f"{module}.{alias.name}"


def _parents(name):
    """``roadpipe.a.b`` -> ``roadpipe``, ``roadpipe.a``: importing a module runs its packages'
    ``__init__``."""
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


@functools.lru_cache(maxsize=None)
def _direct_imports(path, package_dir):
    """Package files that the file `path` imports itself (and their packages' ``__init__``)."""
    try:
        package = _package_of(package_dir, path)
    except ValueError:                                       # not inside the package
        package = None
    found = set()
    for name in _imported_names(ast.parse(path.read_text(), filename=str(path)), package):
        if name.split(".")[0] == PACKAGE:
            found |= {_module_file(package_dir, mod) for mod in [*_parents(name), name]}
    found.discard(None)
    return tuple(sorted(found))


@functools.lru_cache(maxsize=None)
def import_closure(script, package_dir):
    """Source files of the package that `script` imports, directly or through other modules.

    Parameters
    ----------
    script : str or Path
        A Python file (a workflow script, or a module of the package).
    package_dir : str or Path
        The package's source directory (``src/roadpipe``).

    Returns
    -------
    tuple of Path
        The closure's files, sorted, without `script` itself.
    """
    script, package_dir = Path(script).resolve(), Path(package_dir).resolve()
    seen = set()
    todo = [script]
    while todo:
        for found in _direct_imports(todo.pop(), package_dir):
            if found not in seen:
                seen.add(found)
                todo.append(found)
    seen.discard(script)
    return tuple(sorted(seen))


@functools.lru_cache(maxsize=None)
def code_hash(script, package_dir):
    """Hash (16 hex digits) of `script` and the source of its :func:`import_closure`.

    Each file enters with its path relative to its root, so renaming a module changes it too.
    """
    script, package_dir = Path(script).resolve(), Path(package_dir).resolve()
    digest = hashlib.sha256()
    digest.update(script.name.encode())
    digest.update(script.read_bytes())
    for path in import_closure(script, package_dir):
        digest.update(path.relative_to(package_dir).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]
