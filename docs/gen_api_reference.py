"""Generate the API reference pages: one page per public subpackage of nhpbc.

Each page holds a mkdocstrings directive (``::: nhpbc.models``) that renders
the package's ``__all__`` from the google-style docstrings. The packages are
discovered, not listed: a new subpackage (``nhpbc.collision``, say) gets its
page once ``import nhpbc.<name>`` works. ``docs/hooks.py`` adds the pages to
the build and to the "API reference" section of the navigation.
"""

from __future__ import annotations

import importlib
import pkgutil
from dataclasses import dataclass

import nhpbc

#: Folder of the generated pages, relative to docs/.
FOLDER = "api"

#: Top-level modules that are part of the public API besides the subpackages.
EXTRA_MODULES = ("nhpbc.exceptions",)


@dataclass(frozen=True)
class ApiPage:
    """One generated page: the module it documents and its path under docs/."""

    module: str
    path: str
    summary: str


def _summary(module_name: str) -> str:
    doc = importlib.import_module(module_name).__doc__ or ""
    return doc.strip().splitlines()[0] if doc.strip() else ""


def public_modules() -> list[str]:
    """The public subpackages of nhpbc that import, then :data:`EXTRA_MODULES`."""
    names = []
    for info in pkgutil.iter_modules(nhpbc.__path__):
        if not info.ispkg or info.name.startswith("_"):
            continue
        name = f"nhpbc.{info.name}"
        try:
            importlib.import_module(name)
        except ImportError:
            # A package still being written is left out until it imports.
            continue
        names.append(name)
    return names + list(EXTRA_MODULES)


def api_pages() -> list[ApiPage]:
    """One page per public module, e.g. ``api/models.md`` for ``nhpbc.models``."""
    return [
        ApiPage(name, f"{FOLDER}/{name.removeprefix('nhpbc.')}.md", _summary(name))
        for name in public_modules()
    ]


def render_module_page(page: ApiPage) -> str:
    """The markdown of one module's page."""
    return f"# `{page.module}`\n\n::: {page.module}\n"


def render_index() -> str:
    """The API overview page: every module with the first line of its docstring."""
    lines = [
        "# API reference",
        "",
        "Generated from the docstrings (google style) of the public modules. Each page",
        "documents what the module exports in `__all__`; the top-level `nhpbc`",
        "package re-exports the most used names (`nhpbc.simulate`, `nhpbc.Agent`, ...).",
        "Equations are stated once, in the base class of each family, and cited",
        "as [theory](../theory.md) sections and [references](../references.md) keys.",
        "",
        "| Module | Contents |",
        "|---|---|",
    ]
    for page in api_pages():
        link = page.path.removeprefix(f"{FOLDER}/")
        lines.append(f"| [`{page.module}`]({link}) | {page.summary} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(render_index())
