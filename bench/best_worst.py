"""The best and the worst mesh of each category in a benchmark run, as an ``--ids`` list.

    python bench/best_worst.py RUN_DIR
    meshseg benchmark $MESHSEG_DATA/psb $MESHSEG_DATA/psb-extra -c default --k-from auto \\
        --jobs 2 --render --ids "$(python bench/best_worst.py RUN_DIR)" -o best-worst

``RUN_DIR`` is the folder ``meshseg benchmark ... -o RUN_DIR`` wrote; its ``per_mesh.csv``
gives every mesh's 1-RI. The script prints the ids of the lowest and the highest 1-RI of
each category (ties: the lower id), comma separated, for the contact sheet of
docs/quality.md (ours beside the closest person). With ``--table`` it prints a Markdown
table of them instead. With ``--compose SHEET_RUN OUT.png`` it lays out the contact sheet
of the second run (the one with ``--render``) one category a line, best left and worst
right, at half size, as docs/best-worst.png:

    python bench/best_worst.py RUN_DIR --compose best-worst docs/best-worst.png
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path


def best_and_worst(rows: list[dict[str, str]]) -> dict[str, tuple[dict, dict]]:
    """Per category, in order of first appearance: its (best, worst) row by 1-RI."""
    by_category: dict[str, list[dict[str, str]]] = {}
    for row in rows:
        if row.get("status", "ok") == "ok" and row.get("RI"):
            by_category.setdefault(row["category"], []).append(row)
    picked = {}
    for category, members in by_category.items():
        ordered = sorted(members, key=lambda r: (float(r["RI"]), int(r["id"])))
        picked[category] = (ordered[0], ordered[-1])
    return picked


def compose(picked: dict[str, tuple[dict, dict]], sheet_path: Path, out: Path) -> None:
    """One line per category of ``picked``: its best mesh's row of the sheet, then its worst's.

    The contact sheet (``meshseg benchmark --render`` on exactly these ids) has one row of
    equal height per mesh, in id order. The result is half size, in 96 colours.
    """
    from PIL import Image

    ids = sorted({int(r["id"]) for pair in picked.values() for r in pair})
    sheet = Image.open(sheet_path).convert("RGB")
    pitch = sheet.height // len(ids)
    if pitch * len(ids) > sheet.height or pitch < 10:
        raise SystemExit(f"best_worst: {sheet_path} is not a sheet of {len(ids)} meshes")

    def row(mesh_id: int):
        top = ids.index(mesh_id) * pitch
        return sheet.crop((0, top, sheet.width, top + pitch))

    page = Image.new("RGB", (2 * sheet.width, len(picked) * pitch), "white")
    for line, (best, worst) in enumerate(picked.values()):
        page.paste(row(int(best["id"])), (0, line * pitch))
        page.paste(row(int(worst["id"])), (sheet.width, line * pitch))
    page = page.resize((page.width // 2, page.height // 2), Image.LANCZOS)
    page.quantize(colors=96, method=Image.Quantize.MEDIANCUT).save(out, optimize=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a benchmark run's folder")
    parser.add_argument("--table", action="store_true", help="print a Markdown table")
    parser.add_argument(
        "--compose",
        nargs=2,
        type=Path,
        metavar=("SHEET_RUN", "OUT"),
        help="lay out SHEET_RUN/contact_sheet.png (a --render run of these ids) into OUT",
    )
    args = parser.parse_args(argv)
    table = args.run / "per_mesh.csv"
    if not table.is_file():
        print(f"best_worst: {table} not found; give the folder of a benchmark run", file=sys.stderr)
        return 2
    with table.open(newline="") as handle:
        picked = best_and_worst(list(csv.DictReader(handle)))
    if args.compose:
        sheet_run, out = args.compose
        sheet = sheet_run / "contact_sheet.png"
        if not sheet.is_file():
            print(
                f"best_worst: {sheet} not found; run the benchmark with --render", file=sys.stderr
            )
            return 2
        compose(picked, sheet, out)
        return 0
    if args.table:
        print("| category | best (1-RI, people) | worst (1-RI, people) |")
        print("|---|---|---|")
        for category, (best, worst) in picked.items():
            cells = [
                f"{r['id']} ({float(r['RI']):.3f}, {float(r['human_RI']):.3f})"
                for r in (best, worst)
            ]
            print(f"| {category} | {cells[0]} | {cells[1]} |")
        return 0
    ids = sorted({int(r["id"]) for pair in picked.values() for r in pair})
    print(",".join(map(str, ids)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
