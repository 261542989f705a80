"""Sphinx configuration of the arbiter-toolbox documentation (``make docs``).

The build is offline: no intersphinx, no downloads. Mathematics is rendered in the browser by
MathJax, whose files sphinx-mathjax-offline copies into the site, so the pages need no network
either. Warnings are
errors (``sphinx-build -W --keep-going``), and every example of the gallery runs during the
build, so a broken reference or a broken example fails ``make docs`` and so ``make test``.
"""

from __future__ import annotations

import os
import re
import shutil
import sys
from pathlib import Path
from typing import Any

import matplotlib
from docutils import nodes
from docutils.parsers.rst import Directive

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "docs"))  # the gallery's scraper is named "conf._library_figures"
# Headless figures, in the build and in every example it runs.
matplotlib.use("Agg")
os.environ.setdefault("MPLBACKEND", "Agg")

import toolbox  # noqa: E402  (after the path and the backend are set)

project = "arbiter-toolbox"
author = "arbiter-toolbox developers"
copyright = "arbiter-toolbox developers, MIT licence"
version = release = toolbox.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # MathJax from the site itself: the docs work offline
    "sphinx.ext.viewcode",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
]

templates_path = ["_templates"]
exclude_patterns = ["_build", "**.ipynb_checkpoints"]
root_doc = "index"

# -- API reference --------------------------------------------------------------------------
# One page per public object, generated from the autosummary tables of docs/api/*.rst into
# docs/api/generated/ (ignored by git).
autosummary_generate = True
autosummary_imported_members = False
autodoc_typehints = "none"  # the numpydoc sections carry the types, shapes and units
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
numpydoc_show_class_members = False  # members are documented by the class template
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
# Docstring validation runs in `make lint` (docs/apicheck.py), on exactly the objects listed
# here, so the build does not validate a second time.
numpydoc_validation_checks: set[str] = set()

# -- Examples gallery -----------------------------------------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",  # every plot_*.py runs during the build
    "abort_on_example_error": True,
    "only_warn_on_example_error": False,
    "backreferences_dir": "gen_modules/backreferences",
    "doc_module": ("toolbox",),
    "reference_url": {"toolbox": None},
    "download_all_examples": False,
    "remove_config_comments": True,
    "matplotlib_animations": False,
    "within_subsection_order": "FileNameSortKey",
    "image_scrapers": ("conf._library_figures", "matplotlib"),
    "show_memory": False,
    # No sg_execution_times pages: sphinx-gallery's table of run times loads jQuery and
    # DataTables from CDNs, which an offline site cannot. Each example still gives its time.
    "write_computation_times": False,
}


_SAVED: dict[str, set[int]] = {}


def _library_figures(block: Any, block_vars: dict[str, Any], gallery_conf: Any) -> str:
    """Image scraper for the figures the toolbox's ``plot_*`` functions return.

    They build a :class:`matplotlib.figure.Figure` without pyplot (the library never shows a
    figure), which sphinx-gallery's matplotlib scraper does not see: this one saves every such
    Figure bound to a name of the example, once, after the block that made it. It runs
    before the matplotlib scraper, so a pyplot figure (closed once that one saved it) is
    recognised and left alone.

    Parameters
    ----------
    block : tuple
        The code block just run (unused).
    block_vars : dict
        sphinx-gallery's state of the example: its globals and the image paths.
    gallery_conf : dict
        The gallery's configuration.

    Returns
    -------
    str
        The reST of the saved images.
    """
    from matplotlib.figure import Figure
    from sphinx_gallery.scrapers import figure_rst

    seen = _SAVED.setdefault(str(block_vars["src_file"]), set())
    paths = []
    for value in list(block_vars["example_globals"].values()):
        if not isinstance(value, Figure) or id(value) in seen:
            continue
        seen.add(id(value))
        if value.canvas.manager is None:  # pyplot's figures are the next scraper's
            path = next(block_vars["image_path_iterator"])
            value.savefig(path, dpi=100, bbox_inches="tight")
            paths.append(path)
    return figure_rst(paths, gallery_conf["src_dir"])


# -- HTML -----------------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"arbiter-toolbox {release}"
html_static_path: list[str] = []
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "header_links_before_dropdown": 6,
}
html_show_sourcelink = False


# -- Data re-exported by a package ----------------------------------------------------------
def _comment_doc(qualname: str) -> list[str] | None:
    """The ``#:`` comment that documents a module-level name where it is defined.

    A constant re-exported by a package (``toolbox.avoidance.STATUSES``) has its comment in
    the module that defines it (``toolbox.avoidance.safety_filter``), where autodoc does not
    look; without this it shows the docstring of the value's type (``tuple``).

    Parameters
    ----------
    qualname : str
        Dotted name of the constant, as documented.

    Returns
    -------
    list of str or None
        The comment's lines, or None when no toolbox module documents the name.
    """
    from sphinx.pycode import ModuleAnalyzer

    package, _, name = qualname.rpartition(".")
    value = getattr(sys.modules[package], name)
    for modname, module in sorted(sys.modules.items()):
        if not modname.startswith("toolbox") or getattr(module, name, None) is not value:
            continue
        try:
            docs = ModuleAnalyzer.for_module(modname).find_attr_docs()
        except Exception:  # a module without source: look further
            continue
        if ("", name) in docs:
            return list(docs[("", name)])
    return None


def _data_docstring(
    app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]
) -> None:
    if what != "data":
        return
    comment = _comment_doc(name)
    if comment is not None:
        lines[:] = comment
    else:
        from sphinx.util import logging

        logging.getLogger(__name__).warning(
            "%s: a public constant needs a #: comment where it is defined", name
        )


# -- The reports of the repository ----------------------------------------------------------
REPORTS = ROOT / "reports"


def _report_pages() -> list[tuple[str, str, str]]:
    """``(folder, page, title)`` of each report: its ``index.html`` where it has one.

    Returns
    -------
    list of tuple of str
        In folder order; ``page`` is ``index.html`` when the folder holds one (the report's
        web page), else ``report.md``; ``title`` is the first line of ``report.md``.
    """
    pages = []
    for folder in sorted(p for p in REPORTS.iterdir() if (p / "report.md").is_file()):
        title = (folder / "report.md").read_text(encoding="utf-8").splitlines()[0]
        page = "index.html" if (folder / "index.html").is_file() else "report.md"
        pages.append((folder.name, page, title.lstrip("# ").strip()))
    return pages


class ReportList(Directive):
    """``.. report-list::``: a list of the repository's reports, linked where the site has them.

    The build copies ``reports/`` into the site (:func:`_copy_reports`), so the links are
    relative and work offline, from ``docs/_build/html`` as from a web server.
    """

    def run(self) -> list[nodes.Node]:  # noqa: D102  (docutils' hook)
        items = nodes.bullet_list()
        for folder, page, title in _report_pages():
            para = nodes.paragraph()
            para += nodes.reference("", f"reports/{folder}/", refuri=f"reports/{folder}/{page}")
            para += nodes.Text(f": {title} (")
            para += nodes.reference("", "numbers", refuri=f"reports/{folder}/numbers.json")
            para += nodes.Text(", ")
            para += nodes.reference("", "manifest", refuri=f"reports/{folder}/manifest.json")
            para += nodes.Text(")")
            items += nodes.list_item("", para)
        return [items]


# -- The specification ----------------------------------------------------------------------
#: SPEC, the toolbox's mathematical specification: its copy in the repository (so that a
#: clone's site shows it; ``tests/test_docs.py`` checks the copy against the original beside
#: the repository, ``shared/spec/SPEC.md``, where that is present).
SPEC_FILE = ROOT / "docs" / "spec" / "SPEC.md"


class SpecText(Directive):
    """``.. spec-text::``: the text of SPEC, read when the site is built.

    One section per ``## N. Title`` of ``SPEC.md`` (anchor ``spec-N``, so that the page's
    table of contents lists SPEC's § numbers), each holding that section's Markdown as a
    literal block. Without the file (a checkout without ``shared/`` beside it) the page says
    where SPEC lives instead.
    """

    def run(self) -> list[nodes.Node]:  # noqa: D102  (docutils' hook)
        if not SPEC_FILE.is_file():
            return [
                nodes.paragraph(
                    "",
                    "docs/spec/SPEC.md was not found when this site was built; SPEC is "
                    "shared/spec/SPEC.md beside the repository.",
                )
            ]
        text = SPEC_FILE.read_text(encoding="utf-8")
        chunks = re.split(r"^## ", text, flags=re.MULTILINE)
        out: list[nodes.Node] = []
        if chunks[0].strip():
            block = nodes.literal_block(chunks[0].strip(), chunks[0].strip())
            block["language"] = "markdown"
            out.append(block)
        document = self.state.document
        for chunk in chunks[1:]:
            heading, _, body = chunk.partition("\n")
            number = heading.split(".", 1)[0].strip()
            section = nodes.section()
            section["ids"].append(nodes.make_id(f"spec-{number}"))
            section["names"].append(nodes.fully_normalize_name(f"spec §{number}"))
            section += nodes.title("", f"§{heading.strip()}")
            block = nodes.literal_block(body.strip(), body.strip())
            block["language"] = "markdown"
            section += block
            document.note_implicit_target(section, section)
            out.append(section)
        return out


def _copy_reports(app: Any, exception: Exception | None) -> None:
    """Copy ``reports/`` into the built site, so that the reports page's links resolve."""
    if exception is None and app.builder.format == "html":
        shutil.copytree(
            REPORTS,
            Path(app.outdir) / "reports",
            dirs_exist_ok=True,
            ignore=shutil.ignore_patterns(".tmp-*", ".old-*"),
        )


def setup(app: Any) -> None:  # noqa: D103  (Sphinx's hook)
    app.connect("autodoc-process-docstring", _data_docstring)
    app.add_directive("report-list", ReportList)
    app.add_directive("spec-text", SpecText)
    app.connect("build-finished", _copy_reports)
