"""The full-mesh memo: values computed once, on the adjacency the input check found."""

import numpy as np
import trimesh

from meshseg.mesh import geometry
from meshseg.pipeline.memo import FullMeshMemo
from meshseg.pipeline.state import State


def test_a_compute_that_requires_two_arguments_is_given_the_memo() -> None:
    mesh = trimesh.creation.icosphere(1)
    known = geometry.mesh_adjacency(mesh)
    memo = FullMeshMemo(mesh, known)
    got = {}

    def with_memo(full, memo_given):
        got["memo"] = memo_given
        return len(memo_given.adjacency.pairs)

    def mesh_only(full, graph=None):  # an optional second argument is not the memo
        got["graph"] = graph
        return len(full.faces)

    assert memo.get("pairs", with_memo) == len(known.pairs)
    assert got["memo"] is memo
    assert memo.get("faces", mesh_only) == len(mesh.faces)
    assert got["graph"] is None
    assert memo.get("faces", lambda full: -1) == len(mesh.faces)  # computed once


def test_the_memo_keeps_the_adjacency_it_is_given_or_computes_it_once() -> None:
    mesh = trimesh.creation.icosphere(2)
    known = geometry.mesh_adjacency(mesh)
    assert FullMeshMemo(mesh, known).adjacency is known
    memo = FullMeshMemo(mesh)
    computed = memo.adjacency
    assert memo.adjacency is computed
    assert np.array_equal(computed.pairs, known.pairs)
    assert np.array_equal(computed.components, known.components)


def test_a_state_knows_the_adjacency_of_its_full_mesh_only() -> None:
    full = trimesh.creation.icosphere(2)
    known = geometry.mesh_adjacency(full)
    state = State(
        mesh=full,
        full_mesh=full,
        rng=np.random.default_rng(0),
        full_mesh_memo=FullMeshMemo(full, known),
    )
    assert state.adjacency_of(full) is known
    assert state.adjacency_of(full.copy()) is None  # another object: its own is computed
    part = full.submesh([np.arange(10)], append=True)
    assert state.adjacency_of(part) is None
