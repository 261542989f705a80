"""The API reference lists every public name (read from docs/api/*.rst; no Sphinx build)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _apicheck() -> ModuleType:
    spec = importlib.util.spec_from_file_location("apicheck", ROOT / "docs" / "apicheck.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["apicheck"] = module  # dataclasses resolve their module by name
    spec.loader.exec_module(module)
    return module


apicheck = _apicheck()


def test_every_public_name_is_in_the_api_reference() -> None:
    assert apicheck.coverage_problems() == []


@pytest.mark.parametrize("module", apicheck.PUBLIC_MODULES)
def test_the_reference_covers_each_public_module(module: str) -> None:
    names = {e.qualname.rpartition(".")[2] for e in apicheck.entries()}
    missing = set(importlib.import_module(module).__all__) - names
    assert not missing, f"{module}: {sorted(missing)} not in docs/api/*.rst"


def test_a_missing_name_is_reported(tmp_path: Path) -> None:
    # The check itself: a reference without simulate and with a stale row fails, by name.
    rows = [e for e in apicheck.entries() if e.name != "simulate"]
    rows.append(apicheck.Entry("toolbox.world", "no_such_thing", True, "docs/api/x.rst"))
    problems = apicheck.coverage_problems(rows)
    assert "toolbox.simulate is public but not in the API reference" in problems
    assert "docs/api/x.rst: toolbox.world.no_such_thing does not exist" in problems


def test_a_link_without_a_page_is_reported() -> None:
    rows = [e for e in apicheck.entries() if not (e.page and e.name == "VFH")]
    assert "docs/api/toolbox.rst: toolbox.avoidance.VFH is linked but has no page" in (
        apicheck.coverage_problems(rows)
    )


def test_the_checks_are_configured() -> None:
    assert {"GL08", "PR01", "PR02", "RT01"} <= apicheck.configured_checks()


def test_the_repository_s_copy_of_spec_is_the_spec() -> None:
    # docs/spec/SPEC.md is what the site shows; SPEC is written beside the repository. Where
    # that original is present (the maintainers' checkout), the copy must be it, word for
    # word; a clone alone has the copy only.
    copy = ROOT / "docs" / "spec" / "SPEC.md"
    assert copy.read_text(encoding="utf-8").startswith("# ")
    original = ROOT.parent / "shared" / "spec" / "SPEC.md"
    if original.is_file():
        assert copy.read_text(encoding="utf-8") == original.read_text(encoding="utf-8")
