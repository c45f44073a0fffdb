"""Regenerate docs/viewer-example.png, viewer-hierarchy.png and viewer-parts.png.

    .venv/bin/python docs/viewer_screenshots.py

Segments the shipped example (default config) and, for the tree and the parts
slider, the cow of the shared data (``$MESHSEG_DATA/meshes/cow.obj``, with
``-c hierarchical`` and with the default config; the shipped example when
MESHSEG_DATA is unset) with ``--html``, opens each page in headless Chromium
(meshseg.viewer.browser, offline) and saves a screenshot of the window after a
click on a segment (the info panel), on a tree node (its faces highlighted), or
with the parts slider moved four parts below the run's count (the merge tree's
cut). Needs chromium, chromium-driver and selenium (the test extra).
"""

from __future__ import annotations

import io
import os
import sys
import tempfile
from pathlib import Path

from PIL import Image

from meshseg.api import EXAMPLE_MESH
from meshseg.cli import main
from meshseg.viewer.browser import Browser, available

DOCS = Path(__file__).resolve().parent


def _save(png: bytes, path: Path) -> None:
    """Save as an adaptive-palette PNG (the pages are flat colors: this keeps them small)."""
    image = Image.open(io.BytesIO(png)).convert("RGB")
    image.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)
    print(f"wrote {path} ({path.stat().st_size / 1000:.0f} kB)")


def _colored_pixels(png: bytes) -> int:
    """Pixels that are neither background, gray (faces not highlighted) nor dark lines."""
    import numpy as np

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    return int((rgb.max(axis=2) - rgb.min(axis=2) > 40).sum())


def _click_segment(browser: Browser, label: int) -> None:
    pixel = browser.js(f"return window.meshsegViewer.findPixel(0, {label})")
    if pixel is None:
        raise RuntimeError(f"segment {label} is not visible")
    browser.click(pixel["x"], pixel["y"])


def main_() -> int:
    why = available()
    if why:
        sys.stderr.write(f"cannot take screenshots: {why}\n")
        return 1
    data = os.environ.get("MESHSEG_DATA")
    cow = Path(data) / "meshes" / "cow.obj" if data else None
    tree_mesh = cow if cow is not None and cow.is_file() else EXAMPLE_MESH
    with tempfile.TemporaryDirectory() as tmp:
        flat, hier, cut = Path(tmp) / "flat", Path(tmp) / "hier", Path(tmp) / "cut"
        assert main(["segment", "--example", "-o", str(flat), "-q", "--html"]) == 0
        hierarchical = ["-c", "hierarchical", "-o", str(hier), "-q", "--html"]
        assert main(["segment", str(tree_mesh), *hierarchical]) == 0
        assert main(["segment", str(tree_mesh), "-o", str(cut), "-q", "--html"]) == 0
        browser = Browser(1200, 900)
        try:
            browser.open(flat / "example.html")
            browser.js("window.meshsegViewer.setView('iso')")
            _click_segment(browser, 2)
            _save(browser.page_png(), DOCS / "viewer-example.png")

            browser.open(hier / f"{tree_mesh.stem}.html")
            browser.js("window.meshsegViewer.setView('iso')")
            # the level-1 part that splits into the most leaves, at the deepest level
            nodes = {n["id"]: n for n in browser.js("return window.meshsegViewer.meta.tree.nodes")}

            def leaves(n: dict) -> int:
                return sum(leaves(nodes[c]) for c in n["children"]) if n["children"] else 1

            tops = [n for n in nodes.values() if n["depth"] == 1 and n["children"]]
            tops = sorted(tops, key=lambda n: (-leaves(n), -n["area"]))[:4] or [nodes[0]]
            deepest = browser.js("return window.meshsegViewer.meta.tree.levels.length")
            browser.js(
                "const s = document.getElementById('level'); s.value = arguments[0];"
                "s.dispatchEvent(new Event('change'));",
                str(deepest),
            )
            # the node and view that show the most highlighted (colored) pixels
            best = None
            for node in tops:
                browser.js(
                    "document.querySelector(`#tree .node[data-node='${arguments[0]}']`).click()",
                    node["id"],
                )
                for view in ("iso", "front", "back", "side"):
                    browser.js(f"window.meshsegViewer.setView('{view}')")
                    browser.js("window.meshsegViewer.render()")
                    shown = _colored_pixels(browser.canvas_png())
                    if best is None or shown > best[0]:
                        best = (shown, node["id"], view)
            _, node_id, view = best
            browser.js(
                "document.querySelector(`#tree .node[data-node='${arguments[0]}']`).click()",
                node_id,
            )
            browser.js(f"window.meshsegViewer.setView('{view}')")
            _save(browser.page_png(), DOCS / "viewer-hierarchy.png")

            browser.open(cut / f"{tree_mesh.stem}.html")
            browser.js("window.meshsegViewer.setView('iso')")
            parts = browser.js("return window.meshsegViewer.meta.parts")
            if parts is None:
                raise RuntimeError("the page has no parts slider (no merge tree)")
            count = max(parts["min_count"], parts["start"] - 4)
            browser.js(f"window.meshsegViewer.setParts({count})")
            _save(browser.page_png(), DOCS / "viewer-parts.png")
        finally:
            browser.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main_())
