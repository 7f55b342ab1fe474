"""The documentation: navigation, gallery, generated pages, and (with mkdocs) a strict build.

The checks read files and import the generators in docs/; they need neither
mkdocs nor a network. The strict build itself runs in .ci/run; the last test
repeats it when mkdocs is installed.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import re
import subprocess
import sys
import typing
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS))

import gen_yaml_reference  # noqa: E402
import hooks  # noqa: E402

from nhpbc.io.schema import ScenarioSpec  # noqa: E402

SCENARIOS = sorted(p.stem for p in (ROOT / "scenarios").glob("*.yaml"))


def _nav_pages(entries: list) -> list[str]:
    pages = []
    for entry in entries:
        value = next(iter(entry.values())) if isinstance(entry, dict) else entry
        pages += _nav_pages(value) if isinstance(value, list) else [value]
    return pages


def _nav() -> list:
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))
    return config["nav"]


def _table_keys(markdown: str, heading: str) -> list[str]:
    """Keys in the first column of the table under ``## heading``."""
    section = markdown.split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"^\| `([^`]+)` \|", section, flags=re.MULTILINE)


def test_every_nav_page_exists_or_is_generated():
    generated = set(hooks.generated_pages())
    pages = _nav_pages(_nav())
    assert len(pages) >= 10
    missing = [p for p in pages if not (DOCS / p).is_file() and p not in generated]
    assert missing == []


def test_every_hand_written_page_is_in_the_nav():
    # The strict build warns about pages left out of the nav (omitted_files: warn).
    listed = set(_nav_pages(_nav()))
    pages = {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md")}
    assert sorted(pages - listed) == []


def test_api_section_is_filled_with_every_public_package():
    class Config:
        nav = _nav()

    section = next(e for e in hooks.on_config(Config()).nav if hooks.API_SECTION in e)
    listed = set(_nav_pages(section[hooks.API_SECTION]))
    wanted = ["models", "controllers", "potentials", "team", "simulation", "robots", "io", "viz"]
    try:
        importlib.import_module("nhpbc.collision")
        wanted.append("collision")
    except ImportError:
        pass
    for name in wanted:
        assert f"api/{name}.md" in listed, name
    page = hooks.generated_pages()["api/models.md"]
    assert "::: nhpbc.models" in page


def test_gallery_shows_every_scenario_with_a_small_figure():
    gallery = (DOCS / "gallery.md").read_text(encoding="utf-8")
    for name in SCENARIOS:
        assert f"\n### {name}\n" in gallery, f"{name} has no section in docs/gallery.md"
        assert f"`scenarios/{name}.yaml`" in gallery, name
        figure = DOCS / "img" / "gallery" / f"{name}.png"
        assert f"](img/gallery/{name}.png)" in gallery, name
        assert figure.is_file(), figure
        assert figure.stat().st_size < 300_000, f"{figure} is larger than 300 kB"
    shown = set(re.findall(r"^### (\S+)$", gallery, flags=re.MULTILINE))
    assert shown == set(SCENARIOS), "the gallery shows a scenario that is not shipped"


def test_generated_yaml_reference_lists_every_top_level_field():
    page = gen_yaml_reference.render_page()
    keys = _table_keys(page, "ScenarioSpec")
    assert keys == list(ScenarioSpec.model_fields)
    assert {"name", "duration", "agents", "graph"} <= set(keys)


def test_generated_yaml_reference_has_every_model_once_with_its_defaults():
    page = gen_yaml_reference.render_page()
    sections = gen_yaml_reference.collect_sections()
    names = [s.model.__name__ for s in sections]
    assert len(names) == len(set(names))
    for section in sections:
        model = section.model
        keys = [info.alias or name for name, info in model.model_fields.items()]
        assert _table_keys(page, model.__name__) == keys, model.__name__
    # Spot checks against the schema: a required field, a default, a bound.
    assert "| `duration` | float | required | > 0, ≤ 1e+06 | simulated time [s] |" in page
    assert "| `rtol` | float | `1.0e-9` | ≥ 1e-13, ≤ 1 |" in page
    assert "`agents[i].controller (type: pcd_ida_pbc)`" in page


def test_every_schema_model_links_to_the_hand_written_reference():
    names = {s.model.__name__ for s in gen_yaml_reference.collect_sections()}
    # A new schema model needs a place in docs/yaml_reference.md and an entry here.
    assert set(gen_yaml_reference.EXPLAINED_IN) == names
    headings = (DOCS / "yaml_reference.md").read_text(encoding="utf-8")
    for anchor in set(gen_yaml_reference.EXPLAINED_IN.values()):
        # The toc's slugs: lower case, punctuation dropped, spaces to hyphens.
        slugs = {
            re.sub(r"[\s]+", "-", re.sub(r"[^\w\s-]", "", h).strip().lower())
            for h in re.findall(r"^#+ (.+)$", headings, flags=re.MULTILINE)
        }
        assert anchor in slugs, anchor


def test_hand_written_yaml_reference_mentions_every_schema_key():
    text = (DOCS / "yaml_reference.md").read_text(encoding="utf-8")
    missing = []
    for section in gen_yaml_reference.collect_sections():
        for field_name, info in section.model.model_fields.items():
            name = info.alias or field_name  # the YAML key (`lambda` for lambda_)
            # As `key`, `parent.key`, `key.child` or `{key: ...}`.
            if not re.search(r"`\{?(?:[\w\[\]]+\.)*" + re.escape(name) + r"[`:.\[]", text):
                missing.append(f"{section.model.__name__}.{name}")
    assert missing == [], "document these keys in docs/yaml_reference.md"


def test_gain_fields_are_rendered_as_gains():
    assert gen_yaml_reference.format_type(float | list[float] | list[list[float]]) == "gain"
    assert (
        gen_yaml_reference.format_type(float | list[float] | list[list[float]] | None)
        == "gain or null"
    )
    literal = typing.Literal["a", "b"]
    assert gen_yaml_reference.format_type(literal) == "one of `a`, `b`"


@pytest.mark.parametrize(
    ("target", "page", "expected"),
    [
        ("../CHANGELOG.md", "index.md", "repo/CHANGELOG.md"),
        ("../scenarios/README.md", "index.md", "repo/scenarios/README.md"),
        ("../docs/theory.md#notation", "repo/scenarios/README.md", "../../theory.md#notation"),
        ("docs/robots.md", "repo/README.md", "../robots.md"),
        ("theory.md#notation", "gallery.md", "theory.md#notation"),
        ("https://example.org/x.md", "index.md", "https://example.org/x.md"),
        # Not copied into the site: left as it is, for --strict to report.
        ("../pyproject.toml", "index.md", "../pyproject.toml"),
    ],
)
def test_links_out_of_docs_are_rewritten(target, page, expected):
    copied = set(hooks.project_files())
    assert hooks.rewrite_link(target, page, copied) == expected


def test_links_in_code_blocks_are_left_alone():
    class Page:
        class file:
            src_uri = "index.md"

    text = "[a](../CHANGELOG.md)\n```\n[b](../CHANGELOG.md)\n```\n"
    out = hooks.on_page_markdown(text, Page, None, None)
    assert out == "[a](repo/CHANGELOG.md)\n```\n[b](../CHANGELOG.md)\n```\n"


@pytest.mark.skipif(importlib.util.find_spec("mkdocs") is None, reason="docs extra not installed")
def test_strict_build(tmp_path):
    run = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    assert (tmp_path / "site" / "api" / "models" / "index.html").is_file()
    assert (tmp_path / "site" / "yaml_schema" / "index.html").is_file()
