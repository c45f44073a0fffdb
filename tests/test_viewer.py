"""The browser viewer (issue 12): what the pages hold, and what they do in headless Chromium.

The first tests need no browser: the frame, the segment table, the boundary
edges, the tree levels, the page's payloads and the ``view`` command. The
browser tests share one Chromium session (module scope) started offline; they
skip when Chromium, its driver or Selenium is missing, unless
``MESHSEG_REQUIRE_BROWSER=1`` (which ``.ci/run`` sets), and then fail.
"""

from __future__ import annotations

import base64
import io
import json
import os
import re
import zlib
from pathlib import Path

import numpy as np
import pytest
import trimesh

from meshseg.api import EXAMPLE_MESH, segment
from meshseg.cli import main
from meshseg.io.meshes import load_mesh
from meshseg.io.segfile import read_seg, write_seg
from meshseg.labels import renumber
from meshseg.render import segment_colors
from meshseg.viewer import browser as chromium
from meshseg.viewer.model import (
    Labelling,
    boundary_edges,
    segment_table,
    tree_levels,
)
from meshseg.viewer.page import PAGE_BUDGET_BYTES, build_page
from meshseg.viewer.sources import report_page, result_files

from shapes import body_with_limbs

# ------------------------------------------------------------------ helpers


def _meta(page: str) -> dict:
    found = re.search(r'<script type="application/json" id="meshseg-meta">(.*?)</script>', page)
    assert found, "the page has no meta data"
    return json.loads(found.group(1))


def _payload(page: str, spec: dict) -> np.ndarray:
    found = re.search(rf'<script type="text/plain" id="{spec["blob"]}">(.*?)</script>', page)
    assert found, spec
    data = zlib.decompress(base64.b64decode(found.group(1)))
    return np.frombuffer(data, dtype=np.dtype(spec["dtype"]).newbyteorder("<"))


# ------------------------------------------------------------------ no browser


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    """A flat and a hierarchical run of the shipped example, each with its --html page."""
    root = tmp_path_factory.mktemp("viewer")
    flat, hier = root / "flat", root / "hier"
    assert main(["segment", "--example", "-o", str(flat), "-q", "--html"]) == 0
    hierarchical = ["-c", "hierarchical", "-o", str(hier), "-q", "--html"]
    assert main(["segment", "--example", *hierarchical]) == 0
    return {"flat": flat, "hier": hier, "root": root}


def test_segment_table_has_area_shares_neighbours_and_boundary_lengths() -> None:
    cube = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    labels = (cube.triangles_center[:, 0] > 0.4).astype(np.int64)  # the +x side is segment 1
    rows = {r["id"]: r for r in segment_table(cube, labels)}
    assert rows[1]["faces"] == 2 and rows[0]["faces"] == 10
    assert rows[1]["area"] == pytest.approx(1 / 6, abs=1e-6)
    assert rows[1]["neighbours"] == [[0, pytest.approx(4.0)]]
    assert rows[0]["neighbours"] == [[1, pytest.approx(4.0)]]
    assert len(boundary_edges(cube.faces, labels)) == 4


def test_tree_levels_find_each_nodes_label_at_every_level() -> None:
    # 6 faces: level 1 splits {0,1,2,3} | {4,5}; level 2 splits the first into {0,1} | {2,3}
    level1 = np.array([0, 0, 0, 0, 1, 1])
    level2 = np.array([0, 0, 1, 1, 2, 2])
    nodes = [
        {"id": 0, "parent": None, "depth": 0, "faces": 6, "children": [1, 2]},
        {"id": 1, "parent": 0, "depth": 1, "faces": 4, "children": [3, 4]},
        {"id": 2, "parent": 0, "depth": 1, "faces": 2, "children": []},
        {"id": 3, "parent": 1, "depth": 2, "faces": 2, "children": []},
        {"id": 4, "parent": 1, "depth": 2, "faces": 2, "children": []},
    ]
    out = {n["id"]: n["labels"] for n in tree_levels(nodes, [level1, level2])}
    assert out[1] == {1: 0}
    assert out[2] == {1: 1, 2: 2}  # a leaf at depth 1 is still a segment of level 2
    assert out[3] == {2: 0} and out[4] == {2: 1}
    # children whose first faces come in the other order are matched by face count
    nodes[1]["faces"], nodes[2]["faces"] = 2, 4
    flipped = tree_levels(nodes[:3], [np.array([1, 1, 0, 0, 0, 0])])
    assert {n["id"]: n["labels"] for n in flipped}[2] == {1: 0}


def test_page_is_self_contained_with_full_mesh_numbers_when_decimated() -> None:
    mesh = load_mesh(EXAMPLE_MESH)
    labels = (mesh.triangles_center[:, 1] > 0).astype(np.int64)
    page = build_page(mesh, [Labelling("halves", labels)], title="t", budget=2000)
    meta = _meta(page)
    assert meta["mesh"]["decimated"] and meta["mesh"]["shown_faces"] <= 2000
    assert "Display copy" in page
    segments = meta["labellings"][0]["segments"]
    assert sum(s["faces"] for s in segments) == len(mesh.faces)  # the full mesh's counts
    shown = _payload(page, meta["labellings"][0]["labels"])
    assert len(shown) == meta["mesh"]["shown_faces"] and set(shown.tolist()) == {0, 1}
    # nothing outside the page: no src/href attributes, no URL outside the compressed payloads
    assert not re.search(r"\b(src|href)\s*=", page)
    visible = re.sub(r'<script type="text/plain" id="[^"]+">[^<]*</script>', "", page)
    assert "http://" not in visible and "https://" not in visible
    assert len(page) < PAGE_BUDGET_BYTES
    assert meta["labellings"][0]["colors"]["1"] == "#{:02x}{:02x}{:02x}".format(
        *segment_colors([1])[0]
    )


def test_view_command_writes_pages_and_refuses_bad_input(runs, tmp_path: Path, capsys) -> None:
    report = runs["flat"] / "example.json"
    assert main(["view", str(report), "-o", str(tmp_path / "a.html")]) == 0
    meta = _meta((tmp_path / "a.html").read_text())
    assert meta["labellings"][0]["k"] == json.loads(report.read_text())["k"]
    seg = runs["flat"] / "example.seg"
    out = tmp_path / "b.html"
    assert main(["view", str(EXAMPLE_MESH), str(seg), str(seg), "-o", str(out)]) == 0
    assert len(_meta(out.read_text())["panes"]) == 2
    assert main(["view", str(report), str(seg), "-o", str(out)]) == 0  # the run against a .seg
    meta = _meta(out.read_text())
    assert [p["title"].split(" (")[0] for p in meta["panes"]] == ["meshseg", "example"]
    assert main(["view", str(tmp_path / "missing.json"), "-o", str(out)]) == 2
    assert main(["view", str(EXAMPLE_MESH), "-o", str(out)]) == 2  # a mesh needs .seg files
    assert main(["view", str(report), "-o", str(out), "--face-budget", "10"]) == 2
    assert "error" in capsys.readouterr().err


# ------------------------------------------------------------------ in the browser


@pytest.fixture(scope="module")
def browser():
    why = chromium.available()
    if why is not None:
        if os.environ.get("MESHSEG_REQUIRE_BROWSER") == "1":
            pytest.fail(f"MESHSEG_REQUIRE_BROWSER=1 but the browser cannot start: {why}")
        pytest.skip(why)
    session = chromium.Browser()
    yield session
    session.close()


def _pixel_colors(pixels: np.ndarray) -> tuple[list[tuple[int, int, int]], np.ndarray]:
    """The distinct colors of ``pixels`` (n, 3) uint8, and how many pixels have each.

    Each color is packed into one integer first: ``np.unique(axis=0)`` on the rows
    of a screenshot takes 0.3 s, the packed integers 2 ms.
    """
    rgb = pixels.reshape(-1, 3).astype(np.uint32)
    packed, counts = np.unique(rgb[:, 0] << 16 | rgb[:, 1] << 8 | rgb[:, 2], return_counts=True)
    colors = [(int(c >> 16), int(c >> 8 & 255), int(c & 255)) for c in packed]
    return colors, counts


def _colors(png: bytes, min_pixels: int = 12) -> dict[tuple[int, int, int], int]:
    """The colors of at least ``min_pixels`` pixels of a screenshot, but white, and their counts."""
    from PIL import Image

    colors, counts = _pixel_colors(np.asarray(Image.open(io.BytesIO(png)).convert("RGB")))
    return {
        c: int(n)
        for c, n in zip(colors, counts, strict=True)
        if n >= min_pixels and c != (255, 255, 255)
    }


def test_page_loads_offline_with_no_errors_and_no_requests(browser, runs) -> None:
    page = runs["flat"] / "example.html"
    assert browser.open(page) < 30
    logs = browser.logs()
    errors = [e for e in logs["console"] if e["level"] == "SEVERE"]
    assert not errors, errors
    schemes = {r["url"].split(":", 1)[0] for r in logs["requests"]}
    assert "file" in schemes  # the page itself: the requests are logged
    assert schemes <= {"file", "blob", "data"}, logs["requests"]
    assert browser.js("return window.meshsegViewer.faces") == 5842
    assert "segment 0" in browser.js("return document.getElementById('legend').textContent")


def test_screenshot_shows_exactly_k_segment_colors(browser, runs) -> None:
    k = json.loads((runs["flat"] / "example.json").read_text())["k"]
    labels = read_seg(runs["flat"] / "example.seg")
    expected = {tuple(int(v) for v in c) for c in segment_colors(np.unique(labels))}
    browser.open(runs["flat"] / "example.html", "unlit")
    seen: set = set()
    for view in ("front", "side", "top", "iso"):
        browser.js(f"window.meshsegViewer.setView('{view}'); window.meshsegViewer.render()")
        shot = _colors(browser.canvas_png())
        assert sum(shot.values()) > 5000, f"{view}: the canvas is blank"
        seen |= set(shot)
    assert len(seen) == k
    assert seen == expected


def test_click_on_a_segment_shows_its_id_and_neighbours(browser, runs) -> None:
    browser.open(runs["flat"] / "example.html")
    labels = read_seg(runs["flat"] / "example.seg")
    for label in (0, int(np.bincount(labels).argmin())):  # the biggest and the smallest
        pixel = browser.js(f"return window.meshsegViewer.findPixel(0, {label})")
        assert pixel is not None, f"segment {label} is not visible"
        browser.click(pixel["x"], pixel["y"])
        shown = browser.js("return document.getElementById('info-segment').textContent")
        assert shown == f"segment {label}"
        body = browser.js("return document.getElementById('info-body').textContent")
        assert f"{int((labels == label).sum()):,} faces" in body
        assert "boundary length" in body


def test_legend_click_isolates_the_segment(browser, runs) -> None:
    browser.open(runs["flat"] / "example.html", "unlit")
    from selenium.webdriver.common.by import By

    browser.driver.find_element(By.CSS_SELECTOR, '#legend [data-label="3"]').click()
    assert browser.js("return window.meshsegViewer.state().isolated") == 3
    browser.js("window.meshsegViewer.setView('iso'); window.meshsegViewer.render()")
    assert set(_colors(browser.canvas_png())) == {tuple(int(v) for v in segment_colors([3])[0])}


def test_tree_node_click_highlights_exactly_its_faces(browser, runs) -> None:
    hier = runs["hier"]
    nodes = {n["id"]: n for n in json.loads((hier / "example.tree.json").read_text())["nodes"]}
    level1 = read_seg(hier / "example.level1.seg")
    browser.open(hier / "example.html")
    assert browser.js("return document.getElementById('tree-box').hidden") is False
    from selenium.webdriver.common.by import By

    for node_id in (3, 0):
        browser.driver.find_element(By.CSS_SELECTOR, f'#tree .node[data-node="{node_id}"]').click()
        faces = np.array(browser.js("return window.meshsegViewer.highlighted()"))
        assert len(faces) == nodes[node_id]["faces"]
        if node_id:
            # one whole segment of level 1, nothing else
            assert len(set(level1[faces].tolist())) == 1
            assert (level1 == level1[faces[0]]).sum() == len(faces)
        assert browser.js("return window.meshsegViewer.state().node") == node_id
    text = browser.js("return document.getElementById('tree').textContent")
    assert "stop: " in text and "contrast" in text and "k=" in text


def test_compare_view_shows_both_meshes_with_matched_colors_and_one_camera(
    browser, runs, tmp_path
) -> None:
    ours = read_seg(runs["flat"] / "example.seg")
    other = np.where(ours == 0, 0, 1)  # the body against everything else
    other = np.where(other == 0, 7, 2)  # under other ids: matching renames them to ours
    write_seg(tmp_path / "other.seg", other)
    page = tmp_path / "compare.html"
    args = [str(EXAMPLE_MESH), str(runs["flat"] / "example.seg"), str(tmp_path / "other.seg")]
    assert main(["view", *args, "-o", str(page)]) == 0
    browser.open(page, "unlit")
    assert browser.js("return window.meshsegViewer.panes") == 2
    from PIL import Image

    canvas = browser.driver.find_element("css selector", "#canvas-box canvas")
    for turn in range(2):
        image = np.asarray(Image.open(io.BytesIO(browser.canvas_png())).convert("RGB"))
        half = image.shape[1] // 2
        left, right = image[:, :half], image[:, half : 2 * half]
        left_mask = (left != 255).any(axis=2)
        right_mask = (right != 255).any(axis=2)
        assert left_mask.sum() > 3000 and right_mask.sum() > 3000, "a pane is blank"
        # one camera: the same silhouette in both panes
        assert (left_mask ^ right_mask).sum() < 0.01 * left_mask.sum()
        # the body (segment 0 in both) has one color in both panes
        body = tuple(int(v) for v in segment_colors([0])[0])
        lc, rc = set(_pixel_colors(left[left_mask])[0]), set(_pixel_colors(right[right_mask])[0])
        assert body in lc and body in rc
        assert len(rc) == 2 and len(lc) == len(np.unique(ours))
        if turn == 0:  # orbit with the mouse in the left pane; the right one follows
            rect = canvas.rect
            browser.drag(rect["x"] + rect["width"] / 4, rect["y"] + rect["height"] / 2, 120, 40)
            browser.js("window.meshsegViewer.render()")
    assert browser.js("return document.getElementById('pane-titles').children.length") == 2


@pytest.fixture(scope="module")
def benchmark_run(tmp_path_factory) -> Path:
    """``meshseg benchmark --html`` on a two-mesh Princeton-style folder made here.

    The meshes are a 1,500-face body with four limbs: the pages and their scores are the
    point, not the size (the 5,842-face example took three times as long).
    """
    root = tmp_path_factory.mktemp("psb")
    mesh, _ = body_with_limbs(4, 1500)
    centers = mesh.triangles_center
    humans = [
        (centers[:, 1] > 0).astype(np.int64),  # two halves
        (centers[:, 0] > 0) * 2 + (centers[:, 1] > 0),  # four quarters
    ]
    (root / "off").mkdir()
    for mesh_id in (1, 2):
        mesh.export(root / "off" / f"{mesh_id}.off")
        folder = root / "seg" / "Benchmark" / str(mesh_id)
        folder.mkdir(parents=True)
        for j, labels in enumerate(humans):
            write_seg(folder / f"{mesh_id}_{j}.seg", labels)
    out = root / "out"
    assert main(["benchmark", str(root), "-o", str(out), "--k-from", "auto", "--html"]) == 0
    return out


def test_benchmark_html_has_summary_sortable_scores_and_mesh_pages(browser, benchmark_run):
    index = (benchmark_run / "index.html").read_text()
    assert "<h2>Overall</h2>" in index and 'class="sortable"' in index
    assert "<th>human 0</th><th>human 1</th>" in index
    assert not re.search(r"\b(src)\s*=", index)
    browser.driver.get((benchmark_run / "index.html").as_uri())
    ids = "return [...document.querySelectorAll('#meshes tbody tr')].map(r => r.cells[0].innerText)"
    assert browser.js(ids) == ["1", "2"]
    for _ in range(2):  # sort by id: up, then down
        browser.js("document.querySelector('#meshes th').click()")
    assert browser.js(ids) == ["2", "1"]
    assert not [e for e in browser.logs()["console"] if e["level"] == "SEVERE"]
    page = benchmark_run / "meshes" / "1.html"
    browser.open(page)
    assert browser.js("return window.meshsegViewer.panes") == 3
    titles = browser.js(
        "return [...document.querySelectorAll('#pane-titles div')].map(d => d.textContent)"
    )
    assert titles[1].startswith("closest human") and titles[2].startswith("farthest human")
    scores = [float(t.split("1-RI ")[1].rstrip(")")) for t in titles[1:]]
    assert scores[0] <= scores[1]


def test_compare_panes_are_lit_alike(browser, runs, tmp_path) -> None:
    seg = str(runs["flat"] / "example.seg")
    page = tmp_path / "same.html"
    assert main(["view", str(EXAMPLE_MESH), seg, seg, "-o", str(page)]) == 0
    browser.open(page)
    from PIL import Image

    image = np.asarray(Image.open(io.BytesIO(browser.canvas_png())).convert("L"), dtype=float)
    half = image.shape[1] // 2
    left, right = image[40:, :half], image[40:, half : 2 * half]  # below the pane titles
    assert abs(left.mean() - right.mean()) < 1.0, "the panes are not lit the same"


def test_hover_wireframe_and_boundary_toggles(browser, runs) -> None:
    browser.open(runs["flat"] / "example.html")
    pixel = browser.js("return window.meshsegViewer.findPixel(0, 1)")
    from selenium.webdriver.common.actions.action_builder import ActionBuilder

    builder = ActionBuilder(browser.driver, duration=chromium.POINTER_MOVE_MS)
    builder.pointer_action.move_to_location(pixel["x"], pixel["y"])
    builder.perform()
    for _ in range(50):  # the hover is answered after a short pause
        if browser.js("return (document.getElementById('info-segment') || {}).textContent"):
            break
        browser.js("return new Promise(r => setTimeout(r, 20))")
    assert browser.js("return document.getElementById('info-segment').textContent") == "segment 1"

    def dark() -> int:
        browser.js("window.meshsegViewer.render()")
        from PIL import Image

        gray = np.asarray(Image.open(io.BytesIO(browser.canvas_png())).convert("L"))
        return int((gray < 50).sum())

    lines = dark()
    browser.js("document.getElementById('opt-lines').click()")
    no_lines = dark()
    assert no_lines < lines  # the boundary lines are dark
    browser.js("document.getElementById('opt-wire').click()")
    assert dark() > 3 * max(no_lines, 1)  # every edge drawn


def test_decimated_page_reports_the_full_meshs_numbers(browser, tmp_path) -> None:
    mesh = load_mesh(EXAMPLE_MESH)
    labels = (mesh.triangles_center[:, 0] > 0).astype(np.int64)
    page = tmp_path / "small.html"
    page.write_text(build_page(mesh, [Labelling("halves", labels)], title="t", budget=1500))
    browser.open(page)
    assert browser.js("return window.meshsegViewer.faces") <= 1500
    assert "Display copy" in browser.js("return document.getElementById('notes').textContent")
    pixel = browser.js("return window.meshsegViewer.findPixel(0, 1)")
    browser.click(pixel["x"], pixel["y"])
    body = browser.js("return document.getElementById('info-body').textContent")
    assert f"{int(labels.sum()):,} faces" in body  # of the 5,842, not of the display copy


def test_report_charts_the_automatic_k_curve_and_the_stage_timings(tmp_path) -> None:
    from meshseg.viewer.model import k_curves

    assert main(["segment", "--example", "-c", "paper", "-o", str(tmp_path), "-q"]) == 0
    report = json.loads((tmp_path / "example.json").read_text())
    charts = k_curves(report)
    embed = next(s for s in report["stages"] if s["stage"] == "embed")["notes"]
    assert [c["mark"] for c in charts] == [embed["k_auto"]]
    assert charts[0]["y"] == embed["jump_ratios"]
    assert main(["view", str(tmp_path / "example.json"), "-o", str(tmp_path / "p.html")]) == 0
    page = (tmp_path / "p.html").read_text()
    assert page.count('<svg class="chart"') == 1 and f">k={embed['k_auto']}<" in page
    assert '<table class="timings">' in page and "<td>distance</td>" in page


def test_only_meshes_above_the_turning_budget_get_a_lighter_copy() -> None:
    mesh = load_mesh(EXAMPLE_MESH)
    labels = (mesh.triangles_center[:, 0] > 0).astype(np.int64)
    assert "turning" not in _meta(build_page(mesh, [Labelling("halves", labels)], title="t"))
    page = build_page(mesh, [Labelling("halves", labels)], title="t", turning=1000)
    light = _meta(page)["turning"]
    assert light["faces"] <= 1050
    source = _payload(page, light["source"])
    assert len(source) == light["faces"] and 0 <= source.min() and source.max() < len(mesh.faces)
    assert "lighter copy of" in page


def test_a_lighter_copy_is_drawn_while_the_view_turns(browser, tmp_path) -> None:
    mesh = load_mesh(EXAMPLE_MESH)
    labels = (mesh.triangles_center[:, 0] > 0).astype(np.int64)
    page = tmp_path / "turning.html"
    page.write_text(build_page(mesh, [Labelling("halves", labels)], title="t", turning=1000))
    browser.open(page, "unlit")
    v = "window.meshsegViewer"
    both = {tuple(int(x) for x in c) for c in segment_colors([0, 1])}
    assert browser.js(f"return {v}.drawnFaces()") == len(mesh.faces)
    browser.js(f"{v}.setTurning(true); {v}.render()")
    assert browser.js(f"return {v}.drawnFaces()") <= 1050
    shot = _colors(browser.canvas_png())
    assert sum(shot.values()) > 5000 and set(shot) == both  # not blank, the same colors
    browser.js(f"{v}.setTurning(false); {v}.render()")
    assert browser.js(f"return {v}.drawnFaces()") == len(mesh.faces)
    # a real drag: the controls switch to the lighter copy and back on release
    browser.js(
        f"window.seen = []; {v}.controls.addEventListener('change', "
        f"() => window.seen.push({v}.drawnFaces()))"
    )
    box = browser.js("return document.getElementById('canvas-box').getBoundingClientRect()")
    browser.drag(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2, 80, 30)
    seen = browser.js("return window.seen")
    assert seen and max(seen) <= 1050  # every frame of the drag drew the lighter copy
    assert browser.js(f"return {v}.drawnFaces()") == len(mesh.faces)
    assert browser.js(f"return {v}.state().isolated") is None
    # isolating a segment isolates it in the lighter copy too
    browser.js(f"{v}.isolate(1); {v}.setTurning(true); {v}.render()")
    one = {tuple(int(x) for x in segment_colors([1])[0])}
    assert set(_colors(browser.canvas_png())) == one
    browser.js(f"{v}.setTurning(false); {v}.isolate(null)")


# ------------------------------------------------------------------ the parts slider


def _cut(parts: dict, pieces: np.ndarray, count: int) -> np.ndarray:
    """The cut the page's data gives at ``count`` parts, computed as app.js does."""
    n_pieces = parts["n_pieces"]
    parent = list(range(n_pieces))
    for kept, absorbed in parts["merges"][: n_pieces - count]:
        parent[absorbed] = kept
    part, roots = {}, {}
    for p in range(parts["present"]):
        r = p
        while parent[r] != r:
            r = parent[r]
        part[p] = roots.setdefault(r, len(roots))
    return np.array([part[p] for p in pieces.tolist()])


@pytest.fixture(scope="module")
def limbs(tmp_path_factory) -> dict:
    """A body with four limbs, run with the default and the paper config, and their pages."""
    root = tmp_path_factory.mktemp("limbs")
    mesh, _ = body_with_limbs(4, 1500)
    out = {"mesh": mesh}
    for config in ("default", "paper"):
        result = segment(mesh, config)
        page = result_files("limbs", mesh, result, result.report, "limbs.off")["limbs.html"]
        (root / f"{config}.html").write_text(page)
        out[config] = result
        out[f"{config}_page"] = root / f"{config}.html"
    return out


def test_page_holds_the_merge_tree_of_a_default_run_and_none_for_paper(limbs) -> None:
    result = limbs["default"]
    tree = result.tree
    page = limbs["default_page"].read_text()
    parts = _meta(page)["parts"]
    assert parts["n_pieces"] == tree.n_pieces and parts["min_count"] == tree.min_count
    assert parts["start"] == result.k and len(parts["merges"]) == len(tree.merges)
    assert parts["salience"][0] == pytest.approx(tree.scores[0], abs=1e-3)
    pieces = _payload(page, parts["pieces"])
    assert len(pieces) == len(limbs["mesh"].faces)  # one piece per face, a typed array
    for count in range(tree.min_count, tree.n_pieces + 1):
        assert np.array_equal(_cut(parts, pieces, count), result.at(count)), count
    assert np.array_equal(_cut(parts, pieces, result.k), result.labels)  # the run's own cut
    assert parts["colors"]["4"] == _meta(page)["labellings"][0]["colors"]["4"]
    assert limbs["paper"].tree is None
    assert _meta(limbs["paper_page"].read_text())["parts"] is None


def test_view_of_a_hierarchical_run_has_the_tree_and_a_flat_one_none(runs, tmp_path) -> None:
    from meshseg.outputs import tree_from_record

    hier = runs["hier"]
    data = json.loads((hier / "example.tree.json").read_text())
    tree = tree_from_record(data["merge_tree"], read_seg(hier / "example.pieces.seg"))
    level1 = read_seg(hier / "example.level1.seg")
    page = report_page(hier / "example.json")
    parts = _meta(page)["parts"]
    assert parts["start"] == int(level1.max()) + 1  # the slider starts at level 1's count
    pieces = _payload(page, parts["pieces"])
    assert np.array_equal(_cut(parts, pieces, parts["start"]), level1)
    for count in (1, 3, 12, tree.n_pieces):
        assert np.array_equal(_cut(parts, pieces, count), renumber(tree.labels(count)))
    assert _meta(report_page(runs["flat"] / "example.json"))["parts"] is None  # no tree file
    # a pieces file that does not fit: the page, without the slider, says why
    for name in os.listdir(hier):
        (tmp_path / name).write_bytes((hier / name).read_bytes())
    (tmp_path / "example.pieces.seg").write_text("0\n1\n")
    page = report_page(tmp_path / "example.json", mesh=load_mesh(EXAMPLE_MESH))
    assert _meta(page)["parts"] is None
    assert "No parts slider: the merge tree of example.tree.json cannot be used" in page


def _color_key(label: int) -> str:
    return ",".join(str(int(v)) for v in segment_colors([label])[0])


def test_slider_recolors_the_mesh_with_the_cut_at_each_count(browser, limbs) -> None:
    result = limbs["default"]
    tree = result.tree
    v = "window.meshsegViewer"
    browser.open(limbs["default_page"], "unlit")
    slider = browser.js(
        "const s = document.getElementById('parts'); "
        "return [s.min, s.max, s.value, document.getElementById('parts-box').hidden]"
    )
    assert slider == [str(tree.min_count), str(tree.n_pieces), str(result.k), False]

    def text(id_: str) -> str:
        return browser.js(f"return document.getElementById('{id_}').textContent")

    assert text("parts-count") == f"{result.k} parts"
    # a click on a segment: its panel follows the clicked face through the cuts
    pixel = browser.js(f"return {v}.findPixel(0, 3)")
    browser.click(pixel["x"], pixel["y"])
    face = browser.js(f"return {v}.state().selected.face")
    for count in (result.k, 2, 9, tree.n_pieces, tree.min_count, 12):
        browser.js(f"{v}.setParts({count})")
        expected = result.at(count)
        assert np.array_equal(browser.js(f"return {v}.labels(0)"), expected), count
        assert set(browser.js(f"return {v}.colorsOf(0)")) == {_color_key(i) for i in range(count)}
        assert text("parts-count") == f"{count} part{'s' if count > 1 else ''}"
        assert browser.js(f"return {v}.state().cut") == count
        merge = tree.n_pieces - count  # the next merge: one part fewer
        if merge < len(tree.merges):
            assert text("parts-next").endswith(f"salience {round(tree.scores[merge], 4):.3f}")
        else:
            assert text("parts-next") == "no merge left"
        legend = browser.js(
            "return [...document.querySelectorAll('#legend [data-label]')]"
            ".map(r => [Number(r.dataset.label), r.textContent])"
        )
        counts = np.bincount(expected)
        assert [label for label, _ in legend] == list(range(count))
        assert all(f" {counts[label]:,} faces" in row for label, row in legend)
        assert text("info-segment") == f"segment {expected[face]}"
    # a real key press on the slider: one part more
    from selenium.webdriver.common.keys import Keys

    browser.driver.find_element("css selector", "#parts").send_keys(Keys.ARROW_RIGHT)
    assert text("parts-count") == "13 parts"
    assert np.array_equal(browser.js(f"return {v}.labels(0)"), result.at(13))
    # the canvas shows the cut's colors
    browser.js(f"{v}.setParts(7)")
    seen: set = set()
    for view in ("front", "side", "top", "iso"):
        browser.js(f"{v}.setView('{view}'); {v}.render()")
        seen |= set(_colors(browser.canvas_png()))
    assert seen == {tuple(int(x) for x in c) for c in segment_colors(range(7))}
    assert not [e for e in browser.logs()["console"] if e["level"] == "SEVERE"]
    # no merge tree, no slider
    browser.open(limbs["paper_page"])
    assert browser.js("return document.getElementById('parts-box').hidden") is True


def test_slider_cuts_on_a_decimated_copy_number_parts_by_the_full_mesh(browser, limbs, tmp_path):
    from meshseg.viewer.sources import run_page

    result, mesh = limbs["default"], limbs["mesh"]
    page = tmp_path / "small.html"
    html = run_page(mesh, result.labels, [], None, result.report, name="limbs", budget=1000)
    assert _meta(html)["parts"] is None  # no tree given, no slider
    html = run_page(
        mesh, result.labels, [], None, result.report, name="l", budget=1000, merge_tree=result.tree
    )
    page.write_text(html)
    browser.open(page)
    v = "window.meshsegViewer"
    assert browser.js(f"return {v}.faces") <= 1000
    for count in (3, 8):
        browser.js(f"{v}.setParts({count})")
        legend = browser.js(
            "return [...document.querySelectorAll('#legend [data-label]')].map(r => r.textContent)"
        )
        # the full mesh's face counts, each part under its id in Result.at
        counts = np.bincount(result.at(count))
        assert len(legend) == count
        assert all(f"segment {i} · {counts[i]:,} faces" in row for i, row in enumerate(legend))
        assert set(browser.js(f"return {v}.labels(0)")) <= set(range(count))


def test_slider_and_level_picker_take_turns(browser, runs) -> None:
    from meshseg.outputs import tree_from_record

    hier = runs["hier"]
    data = json.loads((hier / "example.tree.json").read_text())
    tree = tree_from_record(data["merge_tree"], read_seg(hier / "example.pieces.seg"))
    level1 = read_seg(hier / "example.level1.seg")
    level2 = read_seg(hier / "example.level2.seg")
    start = int(level1.max()) + 1
    browser.open(hier / "example.html")
    v = "window.meshsegViewer"

    def shown() -> dict:
        return browser.js(
            "return {level: document.getElementById('level').value, "
            "idle: document.getElementById('parts-box').classList.contains('idle'), "
            "slider: document.getElementById('parts').value, "
            "title: document.getElementById('pane-titles').textContent, "
            f"state: {v}.state()}}"
        )

    first = shown()
    assert (first["level"], first["idle"], first["slider"]) == ("1", False, str(start))
    assert np.array_equal(browser.js(f"return {v}.labels(0)"), level1)
    browser.js(f"{v}.setParts(4)")
    now = shown()
    assert now["level"] == "" and now["state"]["level"] is None and now["state"]["cut"] == 4
    assert now["title"] == "4 parts (merge tree)"
    assert np.array_equal(browser.js(f"return {v}.labels(0)"), renumber(tree.labels(4)))
    # a tree node clicked while a cut is shown: the cut stays, the node's faces highlighted
    from selenium.webdriver.common.by import By

    browser.driver.find_element(By.CSS_SELECTOR, '#tree .node[data-node="2"]').click()
    assert browser.js(f"return {v}.state().cut") == 4
    assert np.array_equal(browser.js(f"return {v}.labels(0)"), renumber(tree.labels(4)))
    node = next(n for n in data["nodes"] if n["id"] == 2)
    assert len(browser.js(f"return {v}.highlighted()")) == node["faces"]
    # picking a level returns to it; the slider stays where it was, dimmed
    pick = "const s = document.getElementById('level'); s.value = arguments[0]; "
    pick += "s.dispatchEvent(new Event('change'))"
    browser.js(pick, "2")
    now = shown()
    assert now["state"]["level"] == 2 and now["state"]["cut"] is None
    assert now["idle"] and now["slider"] == "4" and now["title"] == "level 2"
    assert np.array_equal(browser.js(f"return {v}.labels(0)"), level2)
    # the slider back at the run's count and level 1: the same parts, not dimmed
    browser.js(f"{v}.setParts({start})")
    assert np.array_equal(browser.js(f"return {v}.labels(0)"), level1)
    browser.js(pick, "1")
    assert shown()["idle"] is False


# ------------------------------------------------------------------ budgets on a 100k-face page

#: The budgets' margin on a 100k-face page: half of each. A page draws up to the face
#: budget (200,000 faces, FACE_BUDGET; above it a decimated copy), twice this page's faces,
#: and its size and load time grow about linearly with them (docs/viewer.md: the 97k horse
#: 2.47 MB / 0.68 s, the 200k-face copy of the armadillo 5.02 MB / 1.15 s). A 100k page
#: within half of each budget leaves the largest page within the whole of it.
BUDGET_MARGIN = 0.5


@pytest.fixture(scope="module")
def page_100k(tmp_path_factory) -> Path:
    """The ``segment --html`` page of a 100k-face mesh (default config)."""
    root = tmp_path_factory.mktemp("page100k")
    mesh, _ = body_with_limbs(4, 100_000)
    assert 97_000 <= len(mesh.faces) <= 103_000
    path = root / "limbs.ply"
    mesh.export(path)
    assert main(["segment", str(path), "-o", str(root), "-q", "--html"]) == 0
    return root / "limbs.html"


def test_a_100k_face_page_is_within_half_the_8_mb_budget(page_100k: Path) -> None:
    from meshseg.viewer.model import FACE_BUDGET

    assert PAGE_BUDGET_BYTES == 8_000_000 and FACE_BUDGET == 200_000  # the documented figures
    size = page_100k.stat().st_size  # 2.23 MB when written
    assert size <= BUDGET_MARGIN * PAGE_BUDGET_BYTES, f"{size / 1e6:.2f} MB"


@pytest.mark.slow  # three timed loads of a 100k-face page in the browser
def test_a_100k_face_page_loads_within_half_the_5_s_budget(browser, page_100k: Path) -> None:
    from meshseg.viewer.page import LOAD_BUDGET_SECONDS

    assert LOAD_BUDGET_SECONDS == 5.0
    # the best of 3 loads: what the page costs, without the waits of a busy machine (0.6-1.1 s
    # each at load 4.6 on the 2 shared cores; about 6 s each while the machine ran three test
    # suites and two benchmarks at once)
    loads = sorted(browser.open(page_100k) for _ in range(3))
    assert (
        browser.js("return window.meshsegViewer.faces")
        == _meta(page_100k.read_text())["mesh"]["faces"]
    )
    assert loads[0] <= BUDGET_MARGIN * LOAD_BUDGET_SECONDS, f"3 loads, in seconds: {loads}"
