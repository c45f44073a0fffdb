"""The README and the documentation site (docs/, built by MkDocs) stay true.

The config reference in docs/configs.md is the code's, the README's two commands are the ones
CI and the getting-started page run, the generated benchmark tables agree with each other, and
the README's plugin runs.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from meshseg.cli import stages_markdown
from meshseg.pipeline.registry import default_registry

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
README = (ROOT / "README.md").read_text()
TEST_COMMAND = ".venv/bin/python -m pytest"


def page(name: str) -> str:
    return (DOCS / name).read_text()


def builtin_stage_names() -> list[str]:
    return [n for n in default_registry.names() if default_registry.source(n).package == "meshseg"]


def code_blocks(text: str, language: str) -> list[str]:
    return re.findall(rf"^```{language}\n(.*?)^```", text, re.S | re.M)


def section(text: str, heading: str) -> str:
    match = re.search(rf"^## {re.escape(heading)}\n(.*?)(?=^## |\Z)", text, re.S | re.M)
    assert match, f"no section '## {heading}'"
    return match.group(1)


def test_readme_is_at_most_300_lines() -> None:
    assert len(README.splitlines()) <= 300


def test_config_reference_matches_the_code() -> None:
    match = re.search(
        r"<!-- config-reference:start -->\n(.*)<!-- config-reference:end -->",
        page("configs.md"),
        re.S,
    )
    assert match, "docs/configs.md lost its config-reference markers"
    expected = stages_markdown(builtin_stage_names())
    assert match.group(1) == expected, "regenerate with: python docs/update_docs.py"


def test_ci_runs_the_readme_test_command() -> None:
    ci = (ROOT / ".ci" / "run").read_text()
    assert any(block.strip() == TEST_COMMAND for block in code_blocks(README, "bash"))
    assert re.search(rf"^{re.escape(TEST_COMMAND)}$", ci, re.M), "the very same command"


def test_getting_started_gives_the_readme_quick_start() -> None:
    readme = [b.strip() for b in code_blocks(section(README, "Quick start"), "bash")]
    docs = [b.strip() for b in code_blocks(page("getting-started.md"), "bash")]
    assert len(readme) == 2, "the quick start is two commands: install and segment, then test"
    assert readme == docs[:2]
    assert readme[1] == TEST_COMMAND


def test_every_shipped_config_is_documented() -> None:
    configs = page("configs.md")
    for path in sorted((ROOT / "configs").glob("*.yaml")):
        assert f"`{path.stem}`" in README, path.name
        assert f"`{path.stem}`" in configs, path.name


def test_every_page_is_in_the_nav() -> None:
    def pages(entries: list) -> list[str]:
        found = []
        for entry in entries:
            value = next(iter(entry.values())) if isinstance(entry, dict) else entry
            found += pages(value) if isinstance(value, list) else [value]
        return found

    nav = pages(yaml.safe_load((ROOT / "mkdocs.yml").read_text())["nav"])
    assert sorted(nav) == sorted(p.name for p in DOCS.glob("*.md"))


def test_pages_name_no_issues_or_commits() -> None:
    hash_like = re.compile(r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}\b")
    for path in [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]:
        text = path.read_text()
        assert not re.search(r"\bissues?\b|#\d", text, re.I), path.name
        assert not hash_like.search(text), (path.name, hash_like.search(text))


def row(text: str, first_cell: str) -> list[str]:
    """The cells after the first of the table row that starts with ``first_cell``."""
    match = re.search(rf"^\| {re.escape(first_cell)} \|(.*)\|$", text, re.M)
    assert match, f"no table row '{first_cell}'"
    return [cell.strip().strip("*") for cell in match.group(1).split("|")]


def test_the_flat_and_hierarchy_tables_agree() -> None:
    """Level 1 of a hierarchical run is the flat default's labels: same segments, same scores."""
    quality, hierarchy = page("quality.md"), page("hierarchy.md")
    flat = row(quality, "meshseg")[:5]  # 1-RI, HD, GCE, LCE, CD of the generated overall table
    level1 = row(hierarchy, "level 1")  # segments, 1-RI, HD, GCE, LCE, CD
    assert level1[1:6] == flat
    assert level1[0] == row(quality, "all")[1]  # the fold table's mean segments
    default = row(
        quality, "`default` (over-segment and merge, the medoid of three runs)"
    )  # the comparison table
    assert default[:5] == flat and default[5] == level1[0]


def test_the_readme_plugin_runs() -> None:
    from meshseg.testing import run_stage

    (code,) = code_blocks(section(README, "A plugin in 40 lines"), "python")
    assert code in code_blocks(page("plugins.md"), "python"), "plugins.md shows another plugin"
    assert len(code.splitlines()) <= 40
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)

    mesh = trimesh.creation.icosphere(subdivisions=2)
    lone = np.zeros(len(mesh.faces), dtype=np.int64)
    lone[7] = 1  # one face of its own among neighbours of label 0
    smoothed = namespace["smooth"](mesh.face_adjacency, lone, 1)
    assert not smoothed.any()

    state = run_stage(namespace["SmoothLabels"], mesh, rounds=2)
    assert state.labels.shape == (len(mesh.faces),)
    assert state.notes["rounds"] == 2
    with pytest.raises(Exception, match="rounds"):
        run_stage(namespace["SmoothLabels"], mesh, rounds=0)
