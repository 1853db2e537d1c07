"""Documentation is part of the contract: pinned by tests, as datasette does for its hooks."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import pytest

import segpose
from segpose import hookspecs

REPO = Path(__file__).resolve().parents[1]


def _public_objects():
    for mod_info in pkgutil.walk_packages(segpose.__path__, "segpose."):
        if any(part.startswith("_") for part in mod_info.name.split(".")):
            continue
        mod = importlib.import_module(mod_info.name)
        yield mod_info.name, mod
        for name, obj in vars(mod).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != mod.__name__:
                continue
            if inspect.isclass(obj) or inspect.isfunction(obj):
                yield f"{mod.__name__}.{name}", obj
                if inspect.isclass(obj):
                    for mname, meth in vars(obj).items():
                        if not mname.startswith("_") and inspect.isfunction(meth):
                            yield f"{mod.__name__}.{name}.{mname}", meth


def test_every_public_module_class_and_function_has_a_docstring() -> None:
    missing = [name for name, obj in _public_objects() if not (inspect.getdoc(obj) or "").strip()]
    assert not missing, f"undocumented public objects: {missing}"


def test_every_hook_is_documented_with_its_parameters() -> None:
    hooks = [f for n, f in vars(hookspecs).items() if n.startswith("segpose_") and callable(f)]
    assert len(hooks) == 3
    for f in hooks:
        doc = inspect.getdoc(f) or ""
        assert "Parameters" in doc and "register" in doc, f.__name__


def test_readme_gives_the_two_commands_and_ci_calls_the_test_one() -> None:
    readme = (REPO / "README.md").read_text()
    assert "make demo" in readme and "make test" in readme
    assert "make test" in (REPO / ".ci" / "run").read_text()
    make = (REPO / "Makefile").read_text()
    assert re.search(r"^demo:", make, re.M) and re.search(r"^test:", make, re.M)


@pytest.mark.parametrize(
    "page", ["plugins", "datasets", "prefilters", "estimators", "analysis", "runner"]
)
def test_doc_pages_exist(page: str) -> None:
    path = REPO / "docs" / f"{page}.md"
    assert path.is_file() and len(path.read_text()) > 500, f"docs/{page}.md missing or empty"


def test_readme_python_examples_run(capsys) -> None:
    """The quickstart and the write-your-own-estimator examples work as printed."""
    blocks = re.findall(r"```python\n(.*?)```", (REPO / "README.md").read_text(), re.S)
    assert len(blocks) >= 3
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, "README.md", "exec"), namespace)  # check_plugin raises on failure
    assert "FirstFrameSVD" in namespace and "result" in namespace
