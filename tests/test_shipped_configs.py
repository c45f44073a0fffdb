"""Every shipped config runs end to end and keeps the output contract; the other entry paths."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml
from scipy.sparse import coo_matrix, csgraph

import meshseg
from meshseg.api import CONFIG_DIR, resolve_config, shipped_configs
from meshseg.evaluation.metrics import rand_index_error
from meshseg.io.meshes import load_mesh
from meshseg.mesh.geometry import face_adjacency

from shapes import body_with_limbs


@pytest.fixture(scope="module")
def shape() -> tuple[trimesh.Trimesh, np.ndarray]:
    return body_with_limbs(4, 1500)


def _refines(config: str) -> bool:
    """Does the config end its top level with a refining project stage?"""
    stages = yaml.safe_load((CONFIG_DIR / f"{config}.yaml").read_text())["stages"]
    for entry in stages:
        if isinstance(entry, dict) and "project" in entry:
            return (entry["project"] or {}).get("refine", "mincut") == "mincut"
        if entry == "project":
            return True
    return False


def _pieces(mesh: trimesh.Trimesh, labels: np.ndarray) -> np.ndarray:
    """Connected pieces per label, shape (k,)."""
    pairs, _ = face_adjacency(np.asarray(mesh.faces))
    same = pairs[labels[pairs[:, 0]] == labels[pairs[:, 1]]]
    n = len(labels)
    graph = coo_matrix((np.ones(len(same)), (same[:, 0], same[:, 1])), shape=(n, n))
    _, piece = csgraph.connected_components(graph, directed=False)
    return np.array([len(np.unique(piece[labels == k])) for k in range(labels.max() + 1)])


@pytest.mark.parametrize("config", shipped_configs())
def test_every_shipped_config_runs_and_keeps_the_contract(config: str, shape) -> None:
    mesh, truth = shape
    result = meshseg.segment(mesh, config)
    labels = result.labels
    assert labels.shape == (len(mesh.faces),)
    assert set(np.unique(labels)) == set(range(result.k))  # every segment used
    if _refines(config):
        assert np.all(_pieces(mesh, labels) == 1)  # every segment one connected piece
    if config != "paper":
        # the merging configs find the body and the four limbs
        assert rand_index_error(labels, truth) < 0.02


def test_the_configs_that_refine_are_the_ones_the_readme_says() -> None:
    assert _refines("default") and _refines("large") and not _refines("paper")


def test_a_vertices_faces_pair_gives_the_labels_of_the_mesh(shape) -> None:
    mesh, _ = shape
    pair = meshseg.segment((np.asarray(mesh.vertices), np.asarray(mesh.faces)))
    assert np.array_equal(pair.labels, meshseg.segment(mesh).labels)


def test_a_config_file_of_ones_own_with_overrides(tmp_path: Path, shape) -> None:
    mesh, _ = shape
    path = tmp_path / "mine.yaml"
    path.write_text((CONFIG_DIR / "default.yaml").read_text())
    pipeline = meshseg.Pipeline.from_spec(resolve_config(path, {"k": 3}))
    result = pipeline.run(mesh)
    assert result.k == 3
    assert result.report["config_source"] == str(path)


def test_project_without_refinement_is_the_nearest_face_label() -> None:
    mesh, truth = body_with_limbs(4, 6000)
    config = {
        "seed": 0,
        "stages": [
            {"simplify": {"target_faces": 1500}},
            "distance",
            "affinity",
            {"embed": {"k": 5}},
            "seed",
            "kmeans",
            {"project": {"refine": "none"}},
        ],
    }
    plain = meshseg.segment(mesh, config)
    refined = meshseg.segment(mesh, {**config, "stages": [*config["stages"][:-1], "project"]})
    project = next(s for s in plain.report["stages"] if s["stage"] == "project")
    assert "refine_seconds" not in project["notes"]
    assert not np.array_equal(plain.labels, refined.labels)  # refinement moved boundaries
    assert rand_index_error(plain.labels, truth) < 0.02


@pytest.mark.parametrize("suffix", ["obj", "stl", "glb", "ply", "off"])
def test_every_advertised_format_loads_and_segments(tmp_path: Path, suffix: str, shape) -> None:
    mesh, _ = shape
    path = tmp_path / f"shape.{suffix}"
    mesh.export(path)
    loaded = load_mesh(path)
    assert len(loaded.faces) == len(mesh.faces)
    result = meshseg.segment(path)
    assert result.k == 5
    # STL stores no shared vertices; every format must give back the same surface
    assert np.isclose(loaded.area, mesh.area)


def test_off_polygons_of_any_size_are_triangulated(tmp_path: Path) -> None:
    # a closed pentagonal prism: two pentagons and five quads, no triangle at all
    angles = np.linspace(0, 2 * np.pi, 6)[:-1]
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    vertices = np.vstack([np.c_[ring, np.zeros(5)], np.c_[ring, np.ones(5)]])
    polygons = [[4, 3, 2, 1, 0], [5, 6, 7, 8, 9]]
    polygons += [[i, (i + 1) % 5, (i + 1) % 5 + 5, i + 5] for i in range(5)]
    lines = ["OFF", f"{len(vertices)} {len(polygons)} 0"]
    lines += [" ".join(f"{x:.6f}" for x in v) for v in vertices]
    lines += [" ".join(map(str, [len(p), *p])) for p in polygons]
    path = tmp_path / "prism.off"
    path.write_text("\n".join(lines) + "\n")
    mesh = load_mesh(path)
    assert len(mesh.faces) == 2 * 3 + 5 * 2  # an m-gon becomes m - 2 triangles
    pentagon = 5 / 2 * np.sin(2 * np.pi / 5)
    assert np.isclose(mesh.area, 2 * pentagon + 5 * np.linalg.norm(ring[1] - ring[0]))
    assert mesh.is_watertight
    result = meshseg.segment(path)
    assert result.labels.shape == (16,)


def _merge_values(config: str) -> dict:
    """The top-level merge stage's values of a shipped config, as resolved."""
    spec = resolve_config(config)
    stage = next(s for s in spec.stages if s.name == "merge")
    return dict(stage.values)


@pytest.mark.parametrize("config", ["fixed-k", "hierarchical", "hierarchical-large"])
def test_the_configs_built_on_the_default_merge_with_its_salience(config: str) -> None:
    # the salience and its order (threshold: where size_count starts) are the default's, so
    # `-c fixed-k --k n` and the hierarchy's level 1 cut the same tree as `-c default --k n`
    keys = ("threshold", "thickness", "cut", "visibility", "size_area", "size_power")
    keys += ("size_count", "min_area", "visibility_samples")
    default, other = _merge_values("default"), _merge_values(config)
    assert {k: other[k] for k in keys} == {k: default[k] for k in keys}
    assert default["visibility"] > 0
