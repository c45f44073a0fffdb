"""The README stays true: config reference in sync, quick-start commands shared with CI."""

from __future__ import annotations

import re
from pathlib import Path

from meshseg.cli import stages_markdown
from meshseg.pipeline.registry import default_registry

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def builtin_stage_names() -> list[str]:
    return [n for n in default_registry.names() if default_registry.source(n).package == "meshseg"]


def test_config_reference_matches_the_code() -> None:
    match = re.search(
        r"<!-- config-reference:start -->\n(.*)<!-- config-reference:end -->", README, re.S
    )
    assert match, "README lost its config-reference markers"
    expected = stages_markdown(builtin_stage_names())
    assert match.group(1) == expected, "regenerate with: python docs/update_readme.py"


def test_ci_runs_the_readme_test_command() -> None:
    ci = (ROOT / ".ci" / "run").read_text()
    blocks = re.findall(r"```bash\n(.*?)```", README, re.S)
    test_command = ".venv/bin/python -m pytest"
    assert any(block.strip() == test_command for block in blocks)
    assert re.search(rf"^{re.escape(test_command)}\b", ci, re.M)


def test_every_shipped_config_is_documented() -> None:
    for path in sorted((ROOT / "configs").glob("*.yaml")):
        assert f"`{path.stem}`" in README, path.name
