"""The embed stage's ARPACK tolerance: its default, that it reaches ARPACK, and its bounds."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import meshseg
import meshseg.algorithms.spectral as spectral
from meshseg.algorithms.spectral import ARPACK_TOL, leading_eigenvectors
from meshseg.errors import MeshsegError
from meshseg.pipeline.config import config_from_data
from meshseg.stages.embed import EmbedStage


def smooth_matrix(n: int = 400, seed: int = 3) -> np.ndarray:
    """A symmetric float32 affinity-like matrix, large enough for ARPACK."""
    x = np.random.default_rng(seed).uniform(0, 10, n)
    return np.exp(-np.abs(x[:, None] - x[None, :])).astype(np.float32)


def test_default_tolerance_is_the_earlier_fixed_one() -> None:
    # labels must not move: the stage's default is the value ARPACK was always given
    assert ARPACK_TOL == 1e-6
    assert EmbedStage.params["tol"].default == ARPACK_TOL


def test_tolerance_reaches_arpack(monkeypatch) -> None:
    seen: list[float] = []
    eigsh = spectral.spla.eigsh

    def spy(*args, **kwargs):
        seen.append(kwargs["tol"])
        return eigsh(*args, **kwargs)

    monkeypatch.setattr(spectral.spla, "eigsh", spy)
    a = smooth_matrix()
    exact = leading_eigenvectors(a, 5, np.random.default_rng(0), tol=0.0)
    loose = leading_eigenvectors(a, 5, np.random.default_rng(0), tol=1e-2)
    default = leading_eigenvectors(a, 5, np.random.default_rng(0))
    assert seen == [0.0, 1e-2, 1e-6]
    np.testing.assert_allclose(default[0], exact[0], rtol=1e-5)
    np.testing.assert_allclose(loose[0], exact[0], rtol=1e-2)
    residual = np.linalg.norm(a @ exact[1] - exact[1] * exact[0], axis=0)
    assert residual.max() < 1e-4


def test_the_stage_passes_its_tolerance(monkeypatch) -> None:
    seen: list[float] = []
    real = spectral.leading_eigenvectors

    def spy(matrix, k, rng, tol=ARPACK_TOL):
        seen.append(tol)
        return real(matrix, k, rng, tol)

    monkeypatch.setattr("meshseg.stages.embed.leading_eigenvectors", spy)
    mesh = trimesh.creation.icosphere(subdivisions=3)
    result = meshseg.segment(mesh, overrides={"embed.tol": 0.001})
    assert seen and set(seen) == {0.001}
    assert len(result.labels) == len(mesh.faces)


@pytest.mark.parametrize("value", ["-1", "0.9"])
def test_tolerance_out_of_range_is_a_clear_error(value: str) -> None:
    with pytest.raises(MeshsegError, match="tol"):
        config_from_data(
            {"stages": ["distance", "affinity", "embed"]}, overrides=[f"embed.tol={value}"]
        )


def test_negative_tolerance_in_the_function_is_refused() -> None:
    with pytest.raises(MeshsegError, match=r"embed\.tol"):
        leading_eigenvectors(smooth_matrix(), 3, np.random.default_rng(0), tol=-1.0)
