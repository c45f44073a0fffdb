"""bench/best_worst.py: the best and the worst mesh of each category of a benchmark run."""

import csv
from pathlib import Path

from bench_scripts import load_bench

best_worst = load_bench("best_worst")


def write_run(folder: Path, rows: list[tuple[int, str, str, float, str]]) -> Path:
    folder.mkdir()
    with (folder / "per_mesh.csv").open("w", newline="") as handle:
        out = csv.writer(handle)
        out.writerow(["id", "category", "status", "RI", "human_RI"])
        for mesh_id, category, status, ri, human in rows:
            out.writerow([mesh_id, category, status, "" if ri is None else ri, human])
    return folder


def test_ids_of_the_lowest_and_highest_score_per_category(tmp_path, capsys) -> None:
    run = write_run(
        tmp_path / "run",
        [
            (1, "Human", "ok", 0.20, 0.1),
            (2, "Human", "ok", 0.05, 0.1),
            (3, "Human", "ok", 0.05, 0.1),  # a tie with 2: the lower id is the best
            (4, "Human", "failed", None, 0.1),  # no score: left out
            (21, "Cup", "ok", 0.30, 0.1),
            (22, "Cup", "ok", 0.01, 0.1),
        ],
    )
    assert best_worst.main([str(run)]) == 0
    assert capsys.readouterr().out.strip() == "1,2,21,22"
    assert best_worst.main([str(run), "--table"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[2] == "| Human | 2 (0.050, 0.100) | 1 (0.200, 0.100) |"
    assert lines[3] == "| Cup | 22 (0.010, 0.100) | 21 (0.300, 0.100) |"


def test_a_folder_without_a_run_is_one_line(tmp_path, capsys) -> None:
    assert best_worst.main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "per_mesh.csv not found" in err and err.count("\n") == 1


def test_compose_puts_each_categorys_best_left_and_worst_right(tmp_path) -> None:
    import numpy as np
    from PIL import Image

    run = write_run(
        tmp_path / "run",
        [(1, "Human", "ok", 0.2, 0.1), (2, "Human", "ok", 0.1, 0.1),
         (21, "Cup", "ok", 0.05, 0.1), (22, "Cup", "ok", 0.3, 0.1)],
    )  # fmt: skip
    sheet_run = tmp_path / "sheet"
    sheet_run.mkdir()
    colours = {1: (255, 0, 0), 2: (0, 255, 0), 21: (0, 0, 255), 22: (255, 255, 0)}
    sheet = np.zeros((4 * 40, 60, 3), dtype=np.uint8)  # one 40-pixel row per mesh, id order
    for row, mesh_id in enumerate(sorted(colours)):
        sheet[row * 40 : (row + 1) * 40] = colours[mesh_id]
    Image.fromarray(sheet).save(sheet_run / "contact_sheet.png")
    out = tmp_path / "best-worst.png"
    assert best_worst.main([str(run), "--compose", str(sheet_run), str(out)]) == 0
    page = np.asarray(Image.open(out).convert("RGB"))
    assert page.shape == (40, 60, 3)  # 2 lines of 2 rows, at half size
    centre = {
        (line, side): tuple(page[10 + 20 * line, 15 + 30 * side])
        for line in (0, 1)
        for side in (0, 1)
    }
    assert centre == {
        (0, 0): colours[2], (0, 1): colours[1],  # Human: best 2, worst 1
        (1, 0): colours[21], (1, 1): colours[22],  # Cup: best 21, worst 22
    }  # fmt: skip
    assert best_worst.main([str(run), "--compose", str(tmp_path), str(out)]) == 2  # no sheet
