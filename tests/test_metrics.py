"""Benchmark metrics and .seg I/O on tiny hand-made labelings and meshes."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import trimesh

from meshseg.errors import LabelError, MeshsegError, SegFileError
from meshseg.evaluation import metrics
from meshseg.io.segfile import read_seg, write_seg

# ---------------------------------------------------------------- .seg files


def test_seg_roundtrip(tmp_path):
    labels = np.array([3, 0, 0, 12, 7])
    path = tmp_path / "a.seg"
    write_seg(path, labels)
    assert path.read_text() == "3\n0\n0\n12\n7\n"
    back = read_seg(path, n_faces=5)
    assert back.dtype == np.int64
    np.testing.assert_array_equal(back, labels)
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.parametrize(
    "labels",
    [
        [0],
        [5, 5, 5],
        [9, 10, 0, 99, 100, 7, 1000],  # lines of every width, in any order
        [2**40, 3, 2**40 + 1],  # labels too large to be counted: sorted instead
        list(range(30)) * 50,
        np.random.default_rng(0).integers(0, 25, 20000).tolist(),
    ],
)
def test_seg_text_writes_each_label_in_decimal_on_its_own_line(labels):
    from meshseg.io.segfile import seg_text

    expected = "".join(f"{v}\n" for v in labels)
    assert seg_text(np.array(labels)) == expected
    if max(labels) < 2**31:
        assert seg_text(np.array(labels, dtype=np.int32)) == expected
    assert seg_text(np.array(labels).reshape(-1, 1)) == expected


def test_read_seg_trailing_blank_lines_and_crlf(tmp_path):
    path = tmp_path / "a.seg"
    path.write_bytes(b"1\n2\n0\n\n\n")
    np.testing.assert_array_equal(read_seg(path, 3), [1, 2, 0])
    path.write_bytes(b"1\r\n2\r\n 0 \r\n\r\n")
    np.testing.assert_array_equal(read_seg(path, 3), [1, 2, 0])


@pytest.mark.parametrize(
    ("content", "line"),
    [(b"1\n2\nx\n3\n", 3), (b"1\n2.5\n", 2), (b"1\n\n2\n", 2), (b"1 2\n", 1), (b"0\n-1\n", 2)],
)
def test_read_seg_bad_line_names_file_and_line(tmp_path, content, line):
    path = tmp_path / "bad.seg"
    path.write_bytes(content)
    with pytest.raises(SegFileError) as info:
        read_seg(path)
    assert f"bad.seg:{line}:" in str(info.value)


def test_read_seg_count_mismatch_names_both_counts(tmp_path):
    path = tmp_path / "a.seg"
    path.write_text("0\n1\n1\n")
    with pytest.raises(SegFileError) as info:
        read_seg(path, n_faces=5, mesh_name="cup.off")
    message = str(info.value)
    assert "3 labels" in message and "5 faces" in message and "cup.off" in message
    assert "with 3 faces" in message


def test_read_seg_missing_empty_and_binary(tmp_path):
    with pytest.raises(SegFileError, match="not found"):
        read_seg(tmp_path / "none.seg")
    (tmp_path / "empty.seg").write_text("\n\n")
    with pytest.raises(SegFileError, match="no labels"):
        read_seg(tmp_path / "empty.seg")
    (tmp_path / "bin.seg").write_bytes(b"1\n\xff\n")
    with pytest.raises(SegFileError, match="not ASCII"):
        read_seg(tmp_path / "bin.seg")


def test_write_seg_rejects_bad_labels(tmp_path):
    path = tmp_path / "a.seg"
    for bad in (np.zeros((2, 2), int), np.array([0.5, 1.0]), np.array([0, -2]), np.array([])):
        with pytest.raises(LabelError):
            write_seg(path, bad)
    assert not path.exists()
    write_seg(path, np.array([1.0, 2.0]))
    assert path.read_text() == "1\n2\n"


# ---------------------------------------------------------------- brute-force references


def brute_rand_error(a, b):
    """Fraction of face pairs on which the two labelings disagree."""
    pairs = list(itertools.combinations(range(len(a)), 2))
    bad = sum((a[i] == a[j]) != (b[i] == b[j]) for i, j in pairs)
    return bad / len(pairs)


def brute_consistency(a, b, size):
    """GCE, LCE from per-face region sets, region size measured by ``size`` (n,)."""
    n = len(a)
    e12, e21 = [], []
    for f in range(n):
        r1 = {g for g in range(n) if a[g] == a[f]}
        r2 = {g for g in range(n) if b[g] == b[f]}
        e12.append(sum(size[g] for g in r1 - r2) / sum(size[g] for g in r1))
        e21.append(sum(size[g] for g in r2 - r1) / sum(size[g] for g in r2))
    return min(sum(e12), sum(e21)) / n, sum(min(x, y) for x, y in zip(e12, e21, strict=True)) / n


# ---------------------------------------------------------------- hand-computed values


A4 = np.array([0, 0, 1, 1])
B4 = np.array([0, 0, 0, 1])


def test_contingency_table():
    table = metrics.contingency(np.array([5, 5, 9, 9]), np.array([2, 2, 2, 7]))
    dense = np.zeros((2, 2))
    dense[table.rows, table.cols] = table.values
    np.testing.assert_array_equal(dense, [[2, 0], [1, 1]])
    np.testing.assert_array_equal(table.row_sums, [2, 2])
    np.testing.assert_array_equal(table.col_sums, [3, 1])
    weighted = metrics.contingency(A4, B4, np.array([1.0, 2.0, 3.0, 4.0]))
    dense[:] = 0
    dense[weighted.rows, weighted.cols] = weighted.values
    np.testing.assert_array_equal(dense, [[3, 0], [3, 4]])


def test_rand_index_by_hand():
    # C(4,2)=6 pairs; sum C(a_i,2)=2, sum C(b_j,2)=3, sum C(n_ij,2)=1 -> (2+3-2)/6
    assert metrics.rand_index_error(A4, B4) == pytest.approx(0.5)
    assert metrics.rand_index_error(A4, A4) == 0.0
    assert metrics.rand_index_error(np.zeros(5, int), np.arange(5)) == pytest.approx(1.0)


def test_hamming_by_hand():
    a = np.array([0, 0, 1, 1, 2])
    b = np.array([0, 1, 1, 1, 1])
    areas = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    # I_00=1, I_01=2, I_11=7, I_21=5, A=15
    # dh12 = 15 - (1 + 7) = 7; dh21 = 15 - (2 + 7 + 5) = 1
    hd, rm, rf = metrics.hamming(a, b, areas)
    assert rm == pytest.approx(7 / 15)
    assert rf == pytest.approx(1 / 15)
    assert hd == pytest.approx(4 / 15)
    hd2, rm2, rf2 = metrics.hamming(b, a, areas)
    assert (hd2, rm2, rf2) == pytest.approx((hd, rf, rm))


def test_hamming_one_segment_side_has_no_missing_rate():
    areas = np.array([1.0, 1.0, 1.0, 3.0])
    hd, rm, rf = metrics.hamming(np.zeros(4, int), np.array([0, 0, 1, 1]), areas)
    # the one-segment side covers every segment: dh12 = 0; dh21 = 6 - 4
    assert rm == 0.0
    assert rf == pytest.approx(1 / 3)
    assert hd == pytest.approx(1 / 6)


def test_consistency_by_hand():
    # per face E12 = 0, 0, 1/2, 1/2 and E21 = 1/3, 1/3, 2/3, 0
    gce, lce = metrics.consistency_errors(A4, B4)
    assert gce == pytest.approx(min(1.0, 4 / 3) / 4)
    assert lce == pytest.approx(0.5 / 4)
    # region sizes by area [1,1,1,5]: E12 = 0, 0, 5/6, 1/6 and E21 = 1/3, 1/3, 2/3, 0;
    # the mean still runs over the 4 faces
    gce, lce = metrics.consistency_errors(A4, B4, np.array([1.0, 1.0, 1.0, 5.0]))
    assert gce == pytest.approx(min(1.0, 4 / 3) / 4)
    assert lce == pytest.approx((2 / 3) / 4)


def test_metrics_match_brute_force_on_random_labels():
    rng = np.random.default_rng(7)
    for _ in range(5):
        n = int(rng.integers(8, 30))
        a = rng.integers(0, 4, n)
        b = rng.integers(0, 5, n)
        w = rng.uniform(0.1, 2.0, n)
        assert metrics.rand_index_error(a, b) == pytest.approx(brute_rand_error(a, b))
        assert metrics.consistency_errors(a, b) == pytest.approx(
            brute_consistency(a, b, np.ones(n))
        )
        assert metrics.consistency_errors(a, b, w) == pytest.approx(brute_consistency(a, b, w))


@pytest.mark.parametrize("n", [1, 2, 7])
def test_one_segment_and_n_segments_have_zero_consistency_error(n):
    one, each = np.zeros(n, int), np.arange(n)
    other = np.arange(n) % 2
    for x, y in [(one, other), (other, one), (each, other), (other, each), (one, each)]:
        assert metrics.consistency_errors(x, y) == (0.0, 0.0)
        assert metrics.consistency_errors(x, y, np.arange(1.0, n + 1)) == (0.0, 0.0)


def test_relabeling_and_large_labels_change_nothing():
    rng = np.random.default_rng(3)
    a = rng.integers(0, 4, 40)
    b = rng.integers(0, 3, 40)
    w = rng.uniform(0.5, 1.5, 40)
    perm = np.array([10**12, 7, 123456, 3])
    base = (
        metrics.rand_index_error(a, b),
        metrics.hamming(a, b, w),
        metrics.consistency_errors(a, b, w),
    )
    moved = (
        metrics.rand_index_error(perm[a], b + 5),
        metrics.hamming(perm[a], b + 5, w),
        metrics.consistency_errors(perm[a], b + 5, w),
    )
    assert moved[0] == pytest.approx(base[0])
    assert moved[1] == pytest.approx(base[1])
    assert moved[2] == pytest.approx(base[2])


def test_length_mismatch_is_reported():
    with pytest.raises(MeshsegError, match="3 labels"):
        metrics.rand_index_error(np.zeros(4, int), np.zeros(3, int))
    with pytest.raises(MeshsegError, match="weights"):
        metrics.hamming(A4, B4, np.ones(3))
    with pytest.raises(LabelError, match="integers"):
        metrics.rand_index_error(np.array([0.5, 1.0]), np.array([0, 1]))


# ---------------------------------------------------------------- meshes


def grid_box() -> trimesh.Trimesh:
    """Box of side 2 around the origin, subdivided twice: a grid of edge 0.5."""
    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    vertices, faces = trimesh.remesh.subdivide(box.vertices, box.faces)
    vertices, faces = trimesh.remesh.subdivide(vertices, faces)
    return trimesh.Trimesh(vertices, faces, process=True)


def split_at(mesh: trimesh.Trimesh, x: float) -> np.ndarray:
    return (mesh.triangles_center[:, 0] > x).astype(np.int64)


def average_radius(mesh: trimesh.Trimesh) -> float:
    area = mesh.area_faces
    center = mesh.triangles_center
    mean = (area[:, None] * center).sum(axis=0) / area.sum()
    return float((area * np.linalg.norm(center - mean, axis=1)).sum() / area.sum())


def test_cut_discrepancy_of_parallel_planar_cuts():
    mesh = grid_box()
    a, b = split_at(mesh, 0.0), split_at(mesh, 0.5)
    # every vertex of the ring x=0 is one axis edge (0.5) from the ring x=0.5 and back;
    # diagonal edges are longer, so the edge path is the straight one
    radius = average_radius(mesh)
    assert metrics.cut_discrepancy(mesh, a, b) == pytest.approx(0.5 / radius)
    assert metrics.cut_discrepancy(mesh, b, a) == pytest.approx(0.5 / radius)
    # the cap x=1 against the rest: its rim is two axis edges from the ring x=0
    assert metrics.cut_discrepancy(mesh, a, split_at(mesh, 0.9)) == pytest.approx(1.0 / radius)
    assert metrics.cut_discrepancy(mesh, a, a) == 0.0


def test_cut_discrepancy_is_nan_without_a_cut():
    mesh = grid_box()
    one = np.zeros(len(mesh.faces), int)
    assert math.isnan(metrics.cut_discrepancy(mesh, one, split_at(mesh, 0.0)))
    assert math.isnan(metrics.cut_discrepancy(mesh, split_at(mesh, 0.0), one))
    a, b = split_at(mesh, 0.0), split_at(mesh, 0.5)
    many = metrics.score_many(mesh, a, [one, b])
    assert many["CD"] == pytest.approx(metrics.cut_discrepancy(mesh, a, b))
    assert math.isnan(metrics.score_many(mesh, one, [split_at(mesh, 0.0)])["CD"])


def test_score_identity_is_zero_and_symmetric_metrics_are_symmetric():
    mesh = grid_box()
    rng = np.random.default_rng(11)
    a = split_at(mesh, 0.0) + 2 * (mesh.triangles_center[:, 1] > 0.5)
    b = rng.permutation(np.array([4, 9, 1]))[(mesh.triangles_center[:, 2] > -0.5).astype(int)]
    same = metrics.score(mesh, a, a)
    assert set(same) == set(metrics.METRIC_KEYS)
    assert all(value == 0.0 for value in same.values())
    ab, ba = metrics.score(mesh, a, b), metrics.score(mesh, b, a)
    for key in ("RI", "HD", "GCE", "LCE", "GCEf", "LCEf", "CD"):
        assert ab[key] == pytest.approx(ba[key])
    assert (ab["Rm"], ab["Rf"]) == pytest.approx((ba["Rf"], ba["Rm"]))
    assert ab["HD"] == pytest.approx((ab["Rm"] + ab["Rf"]) / 2)
    assert all(value > 0 for value in ab.values())


def test_score_checks_label_count_against_mesh():
    mesh = grid_box()
    n = len(mesh.faces)
    with pytest.raises(LabelError) as info:
        metrics.score(mesh, np.zeros(n - 1, int), np.zeros(n, int))
    assert f"{n - 1} labels" in str(info.value) and f"{n} faces" in str(info.value)


def test_scorer_means_agree_with_single_scores():
    mesh = grid_box()
    centers = mesh.triangles_center
    gts = [split_at(mesh, 0.0), (centers[:, 1] > 0.25).astype(int), split_at(mesh, 0.5)]
    pred = (centers[:, 2] > 0).astype(int)
    scorer = metrics.MeshScorer(mesh)
    many = scorer.score_many(pred, gts)
    singles = [metrics.score(mesh, pred, g) for g in gts]
    humans = metrics.human_consistency(mesh, gts)
    pairs = [metrics.score(mesh, gts[i], gts[j]) for i, j in [(0, 1), (0, 2), (1, 2)]]
    for key in metrics.METRIC_KEYS:
        assert many[key] == pytest.approx(np.mean([s[key] for s in singles]))
        assert humans[key] == pytest.approx(np.mean([s[key] for s in pairs]))
    with pytest.raises(MeshsegError, match="at least two"):
        scorer.human_consistency(gts[:1])
