"""Page size and load time of the browser viewer (``meshseg view`` / ``--html``).

Usage::

    MESHSEG_DATA=/work/shared/data .venv/bin/python bench/bench_viewer.py [--repeat 3]

For the shipped example and, with ``MESHSEG_DATA`` set, the horse (97k faces,
``meshes/horse.off``) and the 800k-face armadillo
(``meshes/armadillo_subdiv2_800k.ply``): segments the mesh (default config),
builds its page (``meshseg.viewer.sources.report_page``) and opens it
``--repeat`` times in headless Chromium from ``file://`` (offline, a new page
each time). Prints a table:

- faces, and the faces the page draws (a decimated copy above the 200k budget);
- page size (MB) and the seconds Python takes to build it;
- load: seconds from ``driver.get`` until the page signals ready (median), and
  the page's own ``performance.now()`` at ready;
- frame: milliseconds to draw one frame after a camera turn (median of 20), in
  SwiftShader (software WebGL on this machine's CPU; a GPU is far faster), at
  rest and while the view turns (the lighter copy the page draws then, above
  50k drawn faces), side by side with the ratio.

The budgets (meshseg.viewer.page): 8 MB per page and 5 s to load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from meshseg.api import EXAMPLE_MESH
from meshseg.cli import main
from meshseg.viewer.browser import Browser, available
from meshseg.viewer.page import LOAD_BUDGET_SECONDS, PAGE_BUDGET_BYTES
from meshseg.viewer.sources import report_page, write_page

SHARED = {
    "horse (~100k)": "meshes/horse.off",
    "armadillo 800k": "meshes/armadillo_subdiv2_800k.ply",
}

#: Draw 20 frames from turning views; reading a pixel back makes each frame finish.
FRAME_SCRIPT = """
const v = window.meshsegViewer, times = [];
const gl = document.querySelector('#canvas-box canvas').getContext('webgl2');
for (let i = 0; i < 20; i++) {
  v.setView(['front', 'iso', 'side', 'back'][i % 4]);
  const t = performance.now();
  v.render();
  gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4));
  times.push(performance.now() - t);
}
return times;
"""


def frame_ms(browser: Browser, turning: bool = False) -> float:
    """Median milliseconds of a frame, at rest or while the view turns."""
    flag = "true" if turning else "false"
    browser.js(f"window.meshsegViewer.setTurning({flag})")
    try:
        return statistics.median(browser.js(FRAME_SCRIPT))
    finally:
        browser.js("window.meshsegViewer.setTurning(false)")


def main_() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3, help="page loads per mesh")
    args = parser.parse_args()
    why = available()
    if why:
        sys.stderr.write(f"bench_viewer: {why}\n")
        return 1
    meshes = {"example": EXAMPLE_MESH}
    data = os.environ.get("MESHSEG_DATA")
    if data:
        for name, rel in SHARED.items():
            path = Path(data) / rel
            if not path.is_file():
                sys.stderr.write(f"bench_viewer: {path} is missing\n")
                return 1
            meshes[name] = path
    else:
        sys.stderr.write("bench_viewer: MESHSEG_DATA is not set; only the example runs\n")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        browser = Browser(1200, 800)
        try:
            for name, path in meshes.items():
                out = Path(tmp) / name.split()[0]
                assert main(["segment", str(path), "-o", str(out), "-q"]) == 0
                report = out / f"{path.stem}.json"
                tick = time.perf_counter()
                page = report_page(report)
                build = time.perf_counter() - tick
                target = write_page(out / f"{path.stem}.html", page)
                loads, ready = [], []
                for _ in range(args.repeat):
                    loads.append(browser.open(target))
                    ready.append(browser.js("return window.meshsegViewer.loadSeconds"))
                    errors = [e for e in browser.logs()["console"] if e["level"] == "SEVERE"]
                    if errors:
                        raise RuntimeError(f"{name}: console errors {errors}")
                meta = browser.js("return window.meshsegViewer.meta.mesh")
                rows.append(
                    (
                        name,
                        meta["faces"],
                        meta["shown_faces"],
                        target.stat().st_size / 1e6,
                        build,
                        statistics.median(loads),
                        statistics.median(ready),
                        frame_ms(browser),
                        frame_ms(browser, turning=True),
                    )
                )
                print(f"{name}: done", file=sys.stderr)
        finally:
            browser.close()
    print(
        "| mesh | faces | drawn | page MB | build s | load s | ready at s | frame ms "
        "| turning ms | rest / turning |\n"
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    )
    for name, faces, shown, size, build, load, ready, frame, turning in rows:
        print(
            f"| {name} | {faces:,} | {shown:,} | {size:.2f} | {build:.2f} | {load:.2f} | "
            f"{ready:.2f} | {frame:.0f} | {turning:.0f} | {frame / turning:.1f} |"
        )
    over = [r[0] for r in rows if r[3] * 1e6 > PAGE_BUDGET_BYTES or r[5] > LOAD_BUDGET_SECONDS]
    print(
        f"\nbudgets: {PAGE_BUDGET_BYTES / 1e6:.0f} MB, {LOAD_BUDGET_SECONDS:.0f} s to load; "
        + (f"over budget: {', '.join(over)}" if over else "every page is within them")
    )
    return 1 if over else 0


if __name__ == "__main__":
    raise SystemExit(main_())
