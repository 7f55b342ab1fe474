"""MkDocs hooks: generated pages, project files, and links that leave docs/.

Registered in ``mkdocs.yml`` under ``hooks:``. Three jobs:

1. Add the generated pages to the build: the scenario schema
   (:mod:`gen_yaml_reference`) and the API reference (:mod:`gen_api_reference`),
   whose modules also fill the "API reference" section of the navigation.
2. Add the project files that the docs link to (README, CHANGELOG,
   CONTRIBUTING, scenarios/README.md, the urdf/ READMEs) as pages under
   ``repo/``, so the site is self-contained.
3. Rewrite links that point out of docs/. The markdown is written to be read
   on a forge as well, so docs/index.md links ``../CHANGELOG.md`` and
   scenarios/README.md links ``../docs/theory.md``; in the site these become
   ``repo/CHANGELOG.md`` and ``../../theory.md``. A link to a repository file
   that is not part of the site is left alone, so ``mkdocs build --strict``
   reports it.
"""

from __future__ import annotations

import posixpath
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mkdocs.structure.files import Files

# The generators sit next to this file; importing them (and this module)
# needs nhpbc but not mkdocs, so tests/test_docs.py runs without the docs extra.
sys.path.insert(0, str(Path(__file__).parent))

import gen_api_reference  # noqa: E402
import gen_yaml_reference  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent

#: Folder of the copied project files in the site, relative to docs/.
REPO_FOLDER = "repo"

#: Title of the navigation section that lists the API pages.
API_SECTION = "API reference"

# Inline links and images: ](target) or ](target "title").
_LINK = re.compile(r"(\]\()([^)\s]+)((?:\s+\"[^\"]*\")?\))")
_FENCE = re.compile(r"^\s*(```|~~~)")


def project_files() -> list[str]:
    """Repository files (paths from the root) that are copied into the site."""
    names = ["README.md", "CHANGELOG.md", "CONTRIBUTING.md", "scenarios/README.md"]
    names += sorted(p.relative_to(ROOT).as_posix() for p in ROOT.glob("urdf/**/README.md"))
    return [name for name in names if (ROOT / name).is_file()]


def generated_pages() -> dict[str, str]:
    """Every page the hooks add, as path under docs/ → markdown."""
    pages = {gen_yaml_reference.PAGE: gen_yaml_reference.render_page()}
    pages[f"{gen_api_reference.FOLDER}/index.md"] = gen_api_reference.render_index()
    for page in gen_api_reference.api_pages():
        pages[page.path] = gen_api_reference.render_module_page(page)
    for name in project_files():
        pages[f"{REPO_FOLDER}/{name}"] = (ROOT / name).read_text(encoding="utf-8")
    return pages


def on_config(config: Any) -> Any:
    """Fill the "API reference" section of the navigation with the API pages."""
    for entry in config.nav or []:
        if isinstance(entry, dict) and API_SECTION in entry:
            section = entry[API_SECTION]
            listed = {next(iter(e.values())) if isinstance(e, dict) else e for e in section}
            for page in gen_api_reference.api_pages():
                if page.path not in listed:
                    section.append({page.module: page.path})
    return config


def on_files(files: Files, config: Any) -> Files:
    """Add the generated pages and the project files to the build."""
    from mkdocs.structure.files import File

    for src_uri, content in generated_pages().items():
        existing = files.get_file_from_path(src_uri)
        if existing is not None:
            files.remove(existing)
        files.append(File.generated(config, src_uri, content=content))
    return files


def _repo_path(src_uri: str) -> str:
    """Where the source of a page lives, as a path from the repository root."""
    if src_uri.startswith(f"{REPO_FOLDER}/"):
        return src_uri.removeprefix(f"{REPO_FOLDER}/")
    return f"docs/{src_uri}"


def rewrite_link(target: str, src_uri: str, copied: set[str]) -> str:
    """The link ``target`` of page ``src_uri`` as it must read in the site."""
    if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith(("#", "/")):
        return target
    path, _, fragment = target.partition("#")
    resolved = posixpath.normpath(posixpath.join(posixpath.dirname(_repo_path(src_uri)), path))
    if resolved.startswith("docs/"):
        site_target = resolved.removeprefix("docs/")
    elif resolved in copied:
        site_target = f"{REPO_FOLDER}/{resolved}"
    else:
        return target
    new = posixpath.relpath(site_target, posixpath.dirname(src_uri) or ".")
    return new + (f"#{fragment}" if fragment else "")


def on_page_markdown(markdown: str, page: Any, config: Any, files: Files) -> str:
    """Point links that leave docs/ at their place in the site."""
    copied = set(project_files())
    src_uri = page.file.src_uri
    lines, in_fence = [], False
    for line in markdown.split("\n"):
        if _FENCE.match(line):
            in_fence = not in_fence
        elif not in_fence:
            line = _LINK.sub(
                lambda m: m.group(1) + rewrite_link(m.group(2), src_uri, copied) + m.group(3),
                line,
            )
        lines.append(line)
    return "\n".join(lines)
