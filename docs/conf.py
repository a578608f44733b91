"""Sphinx configuration of the powerassist documentation (``make docs``).

Offline by design: no intersphinx, no CDN. MathJax comes from the sphinx-mathjax-offline
package (copied into ``_static/mathjax``), the theme (furo) ships its assets, and the tutorial
notebooks are executed by myst-nb with the kernel of the Python that runs Sphinx. The API
pages are written here at each build, one per module of the packages below, so a new module
is documented without editing the docs.
"""

from __future__ import annotations

import os
import pkgutil
import re
import sys
from importlib import import_module
from pathlib import Path

import powerassist

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent

project = "powerassist"
author = "The powerassist developers"
copyright = "2026, The powerassist developers"
release = powerassist.__version__
version = release

extensions = [
    "myst_nb",  # MyST Markdown pages and executed notebooks
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",  # numpydoc-style docstring sections
    "sphinx.ext.viewcode",
    "sphinx-mathjax-offline",  # MathJax from a package: math renders without a network
]

source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "jupyter_execute", ".gitignore", "**.ipynb_checkpoints"]
root_doc = "index"
# command-line options stay as typed: no "--help" turned into an en dash, no curly quotes
smartquotes = False

# MyST
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# notebooks: executed at every build, with the kernel of this interpreter; an error fails
nb_execution_mode = os.environ.get("POWERASSIST_DOCS_EXECUTE", "force")  # "off": faster drafts
nb_execution_timeout = 300
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_kernel_rgx_aliases = {".*": "python3"}
nb_merge_streams = True

# autodoc / napoleon
autodoc_default_options = {"members": True, "show-inheritance": False}
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # signatures keep the annotations; types are in the docstrings
autodoc_preserve_defaults = False  # True fails on some defaults ("pop from empty list")
# a docstring is documented where it is written: an override without one (a concurrent.futures
# Executor's submit, pydrake's TemplateSystem.define) does not show its base's reST
autodoc_inherit_docstrings = False
napoleon_numpy_docstring = True
napoleon_google_docstring = False
napoleon_use_rtype = False
add_module_names = False

html_theme = "furo"
html_css_files = ["tables.css"]  # wide tables: a smaller font (the benchmarks page)
html_title = f"powerassist {release}"
html_static_path = ["_static"]
html_logo = None
html_show_sourcelink = False
html_theme_options = {"navigation_with_keys": True}

# The packages documented, each with the title of its section of the API reference.
API_PACKAGES = {
    "powerassist": "powerassist: top level, core, analysis, app, SSP, export",
    "powerassist.systems": "powerassist.systems: Drake systems",
    "powerassist.diagrams": "powerassist.diagrams: diagram factories",
    "powerassist.studies": "powerassist.studies: the studies",
    "powerassist.fmus": "powerassist.fmus: the project's FMUs",
}
#: Modules not documented: entry points whose import runs them.
API_SKIP = {"powerassist.__main__"}


def _modules(package: str) -> list[str]:
    pkg = import_module(package)
    names = {package}
    for info in pkgutil.walk_packages(pkg.__path__, package + "."):
        if any(
            info.name.startswith(p + ".") or info.name == p
            for p in API_PACKAGES
            if p != package and p.startswith(package + ".")
        ):
            continue  # documented in its own section
        if info.name.startswith(package + ".examples"):
            continue
        names.add(info.name)
    return sorted(names - API_SKIP)


def write_api_pages() -> None:
    """One page per module (``api/generated/MODULE.rst``) and one index per package."""
    out = DOCS / "api" / "generated"
    out.mkdir(parents=True, exist_ok=True)
    wanted = set()
    for package, title in API_PACKAGES.items():
        mods = _modules(package)
        index = out / f"index_{package}.rst"
        lines = [title, "=" * len(title), "", ".. toctree::", "   :maxdepth: 1", ""]
        lines += [f"   {m}" for m in mods]
        _write(index, "\n".join(lines) + "\n")
        wanted.add(index.name)
        for m in mods:
            page = out / f"{m}.rst"
            heading = m
            # a package's page is its docstring: its names are documented in their own modules
            options = "   :no-members:\n" if _is_package(m) else ""
            _write(page, f"{heading}\n{'=' * len(heading)}\n\n.. automodule:: {m}\n{options}")
            wanted.add(page.name)
    for stale in out.glob("*.rst"):
        if stale.name not in wanted | {"cli_reference.rst"}:
            stale.unlink()


def _is_package(name: str) -> bool:
    return hasattr(import_module(name), "__path__")


def _write(path: Path, text: str) -> None:
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


_LITERAL = re.compile(r"(``.*?``|`[^`]*`)")
#: ``|x|`` in the docstrings is an absolute value (or a norm), never a reST substitution.
_ABS = re.compile(r"(?<![\\|\w])\|(?=[^\s|])([^|\n]*?[^\s|\\])\|(?![|\w])")


def _escape_bars(text: str) -> str:
    parts = _LITERAL.split(text)  # leave literals and roles alone
    return "".join(p if i % 2 else _ABS.sub(r"\\|\1\\|", p) for i, p in enumerate(parts))


#: The project's issue-tracker references ("(issue #11)", "issue #22: ..."): they mean nothing
#: to a reader of the documentation, which shows the docstrings without them.
_ISSUE_REFS = (
    (re.compile(r"\s*\((?:see )?issue #\d+(?:\s+(?:sec\.|part|item)\s*[\d.]+)?\)"), ""),
    (re.compile(r"\bissue #\d+(?:\s+(?:sec\.|part|item)\s*[\d.]+)?\s*[:;,]\s*", re.I), ""),
    (re.compile(r"\bissue #\d+'s\b", re.I), "the"),
    (re.compile(r"\s*\bissue #\d+(?:\s+(?:sec\.|part|item)\s*[\d.]+)?", re.I), ""),
)


def _without_issue_refs(line: str) -> str:
    text = line.lstrip()
    for pattern, repl in _ISSUE_REFS:
        text = pattern.sub(repl, text)
    return line[: len(line) - len(line.lstrip())] + text.lstrip()  # the indentation kept


def _docstring(app, what, name, obj, options, lines):
    for i, line in enumerate(lines):
        if "issue #" in line.lower():
            lines[i] = line = _without_issue_refs(line)
        if "|" in line and not line.lstrip().startswith(("+", "|")):  # not a grid table
            lines[i] = _escape_bars(line)


def _skip(app, what, name, obj, skip, options):
    # a study's ``run = STUDY.run`` is documented once, as powerassist.core.study.Study.run
    if name == "run" and type(obj).__name__ == "method" and type(obj.__self__).__name__ == "Study":
        return True
    return None


def setup(app):
    app.connect("autodoc-process-docstring", _docstring)
    app.connect("autodoc-skip-member", _skip)


def write_cli_page() -> None:
    """``api/generated/cli_reference.rst``: every command's ``--help``, from the parser itself.

    The help texts are plain text (the CLI strips docstring markup), so each is shown as it
    prints, in a literal block: nothing is reinterpreted as reST.
    """
    os.environ["COLUMNS"] = "88"  # argparse's wrap width: what the page shows without scrolling
    from powerassist.app.cli import _parsers, build_parser

    lines = [
        "Command-line reference",
        "======================",
        "",
        "Every command of ``powerassist`` with the text its ``--help`` prints, generated from the",
        "parser at each build. Every command also takes ``--quiet`` (print only errors). Bad input",
        "gives a one-line error and exit status 2; a failure exit status 1.",
        "",
    ]
    for parser in _parsers(build_parser()):
        title = f"``{parser.prog}``"
        lines += [title, "-" * len(title), "", ".. code-block:: text", ""]
        lines += [("   " + line).rstrip() for line in parser.format_help().splitlines()]
        lines.append("")
    out = DOCS / "api" / "generated" / "cli_reference.rst"
    out.parent.mkdir(parents=True, exist_ok=True)
    _write(out, "\n".join(lines))


write_api_pages()
write_cli_page()
os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, str(DOCS))
