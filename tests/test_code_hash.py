"""Rerun hashes: each rule's `code` param is derived from its script's roadpipe import closure."""
import ast
from pathlib import Path

import pytest

from roadpipe.applications.workflow_support import code_hash, import_closure

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "roadpipe"
SCRIPTS = ROOT / "workflow" / "scripts"


def _stems(script, package_dir=SRC):
    return {p.relative_to(package_dir).with_suffix("").as_posix()
            for p in import_closure(script, package_dir)}


def test_figure_closure_includes_plots_road_and_assess():
    # figure.py imports io and plots; plots imports road at module level, and select (hence
    # assess) and report inside functions
    closure = {Path(s).name for s in _stems(SCRIPTS / "figure.py")}
    assert {"plots", "road", "assess", "io", "scripting", "__init__"} <= closure
    assert "trainbr" in closure           # plots -> experiment (in a function) -> narx -> trainbr


def test_table_closure_is_only_what_it_imports():
    # a negative control: the closure is not simply "every module"
    assert _stems(SCRIPTS / "table.py") == {
        "__init__", "io", "physics/__init__", "physics/vehicle",
        "applications/__init__", "applications/scripting", "applications/tables"}


def _package(tmp_path):
    pkg = tmp_path / "roadpipe"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("__version__ = '0'\n")
    (pkg / "a.py").write_text("from . import b\nfrom . import __version__\n")
    (pkg / "b.py").write_text("def f():\n    from roadpipe.sub.c import g\n    return g\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "c.py").write_text("from ..d import h\ng = 1\n")
    (pkg / "d.py").write_text("import roadpipe.e\nh = 2\n")
    (pkg / "e.py").write_text("import numpy\n")
    (pkg / "unused.py").write_text("x = 0\n")
    script = tmp_path / "script.py"
    script.write_text("import json\nfrom roadpipe import a\n")
    return pkg, script


def test_closure_follows_relative_function_level_and_dotted_imports(tmp_path):
    pkg, script = _package(tmp_path)
    assert _stems(script, pkg) == {"__init__", "a", "b", "sub/__init__", "sub/c", "d", "e"}


def test_editing_a_module_in_the_closure_changes_the_hash_and_others_do_not(tmp_path):
    pkg, script = _package(tmp_path)
    before = code_hash(script, pkg)
    (pkg / "unused.py").write_text("x = 1\n")
    code_hash.cache_clear()
    assert code_hash(script, pkg) == before
    (pkg / "e.py").write_text("import numpy  # edited\n")
    code_hash.cache_clear()
    assert code_hash(script, pkg) != before
    code_hash.cache_clear()


def _direct_roadpipe_modules(script):
    """roadpipe modules a script names in its own import statements."""
    out = set()
    for node in ast.walk(ast.parse(script.read_text())):
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "roadpipe":
            sub = node.module.partition(".")[2].replace(".", "/")
            module = sub if (SRC / f"{sub}.py").is_file() else f"{sub}/__init__".lstrip("/")
            out.add(module)
            out |= {f"{sub}/{a.name}".lstrip("/") for a in node.names
                    if (SRC / sub / f"{a.name}.py").is_file()}
        elif isinstance(node, ast.Import):
            out |= {a.name.partition(".")[2].replace(".", "/") for a in node.names
                    if a.name.startswith("roadpipe.")}
    return out


@pytest.fixture(scope="module")
def workflow_rules():
    from snakemake.api import SnakemakeApi
    from snakemake.settings.types import (ConfigSettings, OutputSettings, Quietness,
                                          ResourceSettings, StorageSettings)

    with SnakemakeApi(OutputSettings(quiet={Quietness.ALL})) as api:
        wf = api.workflow(
            resource_settings=ResourceSettings(cores=1),
            config_settings=ConfigSettings(configfiles=[ROOT / "config" / "ci.yaml"]),
            storage_settings=StorageSettings(),
            snakefile=ROOT / "Snakefile",
            workdir=ROOT,
        )
        yield list(wf._workflow.rules)


def test_every_rule_hashes_its_own_scripts_import_closure(workflow_rules):
    checked = 0
    for rule in workflow_rules:
        if not rule.script:
            continue
        script = (ROOT / "workflow" / "rules" / rule.script).resolve()
        params = dict(rule.params.items())
        assert "code" in params, f"rule {rule.name} has no code param"
        assert params["code"] == code_hash(script, SRC), f"rule {rule.name}: not its script's hash"
        missing = _direct_roadpipe_modules(script) - _stems(script)
        assert not missing, f"rule {rule.name}: closure misses {missing}"
        checked += 1
    assert checked >= 15

