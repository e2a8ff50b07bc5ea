"""fbl_cli's public API: what `import fbl_cli` offers, that it loads lazily and changes nothing global, and the
docstring examples (each an independent run, checked in its own text)."""

import doctest
import os
import subprocess
import sys
from pathlib import Path

import pytest

import fbl_cli

ROOT = Path(__file__).resolve().parents[1]
PUBLIC = {"load_study", "simulate", "modes", "run_sweep", "run_control", "report"}


@pytest.mark.parametrize("name", sorted(PUBLIC) + ["study_reference"])
def test_docstring_example_runs(name, monkeypatch):
    """Each public function's Examples section, run as `pytest --doctest-modules` would run it."""
    monkeypatch.chdir(ROOT)  # the examples name studies/ as a user in the repository would
    function = getattr(fbl_cli, name)
    module = sys.modules[function.__module__]
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    for test in doctest.DocTestFinder().find(function, name, module=module, globs=vars(module).copy()):
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.attempted >= 2 and result.failed == 0


def test_public_functions_are_exported_and_documented():
    assert PUBLIC <= set(fbl_cli.__all__)
    for name in PUBLIC:
        doc = getattr(fbl_cli, name).__doc__
        for part in ("Parameters", "Returns", "Examples"):
            assert part in doc, f"{name}: no {part} section"


def test_import_is_cheap_and_has_no_side_effects():
    """`import fbl_cli` loads neither numpy nor matplotlib and sets no environment variable."""
    code = ("import os, sys; before = dict(os.environ); import fbl_cli; "
            "print(sorted(m for m in ('numpy', 'matplotlib', 'scipy', 'pandas') if m in sys.modules)); "
            "print(dict(os.environ) == before)")
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS") and k != "MPLBACKEND"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout
    assert out.split("\n")[:2] == ["[]", "True"]


def test_unknown_attribute_is_an_attribute_error():
    try:
        fbl_cli.no_such_thing
    except AttributeError as exc:
        assert "no_such_thing" in str(exc)
    else:
        raise AssertionError("fbl_cli.no_such_thing did not raise")


@pytest.mark.parametrize("package", ["fbl_cli.multibody", "fbl_cli.mechanism"])
def test_packages_load_their_modules_when_a_name_is_asked_for(package):
    """`fbl_cli.multibody` and `fbl_cli.mechanism` import no module of theirs until one of their names is used
    (PEP 562), then the one that holds it: a trim does not load the integrator and its numba step; and every
    name of ``__all__`` is there, the same object as in its module."""
    code = ("import importlib, sys; p = importlib.import_module(%r); "
            "print(sorted(m for m in sys.modules if m.startswith(%r + '.')))" % (package, package))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
    import importlib

    module = importlib.import_module(package)
    for name in module.__all__:
        value = getattr(module, name)
        home = getattr(value, "__module__", None)
        if home and home.startswith(package + "."):
            assert getattr(importlib.import_module(home), name) is value
    assert set(module.__all__) <= set(dir(module))
    with pytest.raises(AttributeError, match="no_such_thing"):
        module.no_such_thing
