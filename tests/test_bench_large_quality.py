"""The helpers of bench/bench_large_quality.py: subdivision with parents, labels carried back."""

from __future__ import annotations

import numpy as np
import trimesh

from meshseg.api import resolve_config

from bench_scripts import load_bench

bench = load_bench("bench_large_quality")


def test_subdivided_faces_know_the_face_they_came_from() -> None:
    mesh = trimesh.creation.icosphere(subdivisions=1)
    big, parent = bench.subdivided(mesh, 2)
    assert len(big.faces) == 16 * len(mesh.faces)
    assert np.array_equal(np.bincount(parent, minlength=len(mesh.faces)), np.full(80, 16))
    # every child's centroid lies inside its parent's triangle
    corners = mesh.triangles[parent]
    inside = trimesh.triangles.points_to_barycentric(corners, big.triangles_center)
    assert (inside > -1e-9).all()
    assert np.isclose(big.area, mesh.area)


def test_labels_go_back_by_majority_of_the_children() -> None:
    parent = np.array([0, 0, 0, 1, 1, 1, 1, 2, 2])
    labels = np.array([2, 2, 1, 0, 3, 3, 3, 1, 0])
    back = bench.carried_back(labels, parent, 3)
    # face 2's children tie 1:1 and take the smaller label
    assert back.tolist() == [2, 3, 0]


def test_every_variant_is_a_valid_default_config_with_the_prestep_taken() -> None:
    for overrides in bench.VARIANTS.values():
        spec = resolve_config("default", {**bench.PRESTEP, **overrides})
        simplify = spec.stages[0].values
        assert simplify["prestep_faces"] == 30000
        # 16 times the smallest benchmark mesh (2.7k faces) is above it
        assert 16 * 2700 > simplify["prestep_faces"]


def test_the_grid_variants_differ_from_the_default_only_in_the_grid() -> None:
    def simplify(variant: str) -> dict:
        return (
            resolve_config("default", {**bench.PRESTEP, **bench.VARIANTS[variant]}).stages[0].values
        )

    default = simplify("default")
    assert default["prestep_sloppy"] == 10.0 and default["prestep_backend"] == "meshoptimizer"
    assert simplify("no-grid") == {**default, "prestep_sloppy": None}
    assert simplify("grid-2x") == {**default, "prestep_sloppy": 2.0}
