"""Writes RESULTS_DIR/table.md from the variants' pseudo_pose_lift.json (one row each).

Each variant is a folder RESULTS_DIR/<variant>/ made by scripts/pseudo_pose_lift.py,
with the IK run's manifest copied in as ik_manifest.json (for the residual).

Usage: python3 scripts/lift_table.py RESULTS_DIR VARIANT [VARIANT ...]
"""
import json
import pathlib
import sys

HANDLES = ("mug:handle", "kettle:handle", "pan:handle")


def f1(v):
  return "-" if v is None else f"{v:.1f}"


def table(results: pathlib.Path, variants: list[str]) -> str:
  lines = ["| variant | mean fingertip residual (mm) | lifted % | mug, kettle, pan handles lifted "
           "| pushed >= 2 cm % | knocked over or off % | >= 2 fingertips on it, closed % "
           "| fingertips > 5 mm inside % | median fingertip depth (mm) "
           "| rows with a fingertip > 5 mm inside % | other hand geoms > 5 mm inside % "
           "| median deepest, fingertip / other (mm) |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
  for v in variants:
    f = results / v / "pseudo_pose_lift.json"
    if not f.exists():
      continue
    j = json.loads(f.read_text())
    t, g = j["overall"], j["groups"]
    man = results / v / "ik_manifest.json"
    res = json.loads(man.read_text())["residual_mm"]["mean"] if man.exists() else None
    handles = sum(g[k]["lifted"] for k in HANDLES if k in g)
    handle_rows = sum(g[k]["rows"] for k in HANDLES if k in g)
    lines.append(f"| {v} | {f1(res)} | {f1(t['lifted_pct'])} | {handles} of {handle_rows} "
                 f"| {f1(t['pushed_pct'])} | {f1(t['fell_pct'])} | {f1(t['closed_on_object_pct'])} "
                 f"| {f1(t['fingertips_over_5mm_pct'])} | {f1(t['median_fingertip_pen_mm'])} "
                 f"| {f1(t['pen_tip_over_5mm_pct'])} | {f1(t['pen_hand_over_5mm_pct'])} "
                 f"| {f1(t['median_pen_tip_mm'])} / {f1(t['median_pen_hand_mm'])} |")
  return "\n".join(lines) + "\n"


if __name__ == "__main__":
  if len(sys.argv) < 3:
    sys.exit(__doc__)
  out = pathlib.Path(sys.argv[1])
  text = table(out, sys.argv[2:])
  (out / "table.md").write_text(text)
  print(text, end="")
