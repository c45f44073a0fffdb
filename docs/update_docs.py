"""Regenerate the README's config reference from the code: python docs/update_readme.py"""

from __future__ import annotations

import re
from pathlib import Path

from meshseg.cli import stages_markdown
from meshseg.pipeline.registry import default_registry

README = Path(__file__).resolve().parents[1] / "README.md"


def main() -> None:
    names = [n for n in default_registry.names() if default_registry.source(n).package == "meshseg"]
    text = README.read_text()
    new = re.sub(
        r"(<!-- config-reference:start -->\n).*(<!-- config-reference:end -->)",
        lambda m: m.group(1) + stages_markdown(names) + m.group(2),
        text,
        flags=re.S,
    )
    README.write_text(new)


if __name__ == "__main__":
    main()
