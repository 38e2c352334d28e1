"""Writes table.md beside this file from the variants' pseudo_pose_lift.json.

Usage: python3 docs/results/cpu-2026-12-18d-clearance-ik/collate.py
"""
import json
import pathlib

HERE = pathlib.Path(__file__).resolve().parent
VARIANTS = ["default", "pp0.5", "c1.0", "ppc1.0", "ppc3.0"]
HANDLES = ("mug:handle", "kettle:handle", "pan:handle")
f1 = lambda v: "-" if v is None else f"{v:.1f}"

lines = ["| variant | mean fingertip residual (mm) | lifted % | mug, kettle, pan handles lifted "
         "| pushed >= 2 cm % | knocked over or off % | >= 2 fingertips on it, closed % "
         "| fingertips > 5 mm inside % | median fingertip depth (mm) "
         "| rows with a fingertip > 5 mm inside % | other hand geoms > 5 mm inside % "
         "| median deepest, fingertip / other (mm) |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|"]
for v in VARIANTS:
  f = HERE / v / "pseudo_pose_lift.json"
  if not f.exists():
    continue
  j = json.loads(f.read_text())
  t, g = j["overall"], j["groups"]
  man = HERE / v / "ik_manifest.json"
  res = json.loads(man.read_text())["residual_mm"]["mean"] if man.exists() else None
  handles = sum(g[k]["lifted"] for k in HANDLES if k in g)
  handle_rows = sum(g[k]["rows"] for k in HANDLES if k in g)
  lines.append(f"| {v} | {f1(res)} | {f1(t['lifted_pct'])} | {handles} of {handle_rows} "
               f"| {f1(t['pushed_pct'])} | {f1(t['fell_pct'])} | {f1(t['closed_on_object_pct'])} "
               f"| {f1(t['fingertips_over_5mm_pct'])} | {f1(t['median_fingertip_pen_mm'])} "
               f"| {f1(t['pen_tip_over_5mm_pct'])} | {f1(t['pen_hand_over_5mm_pct'])} "
               f"| {f1(t['median_pen_tip_mm'])} / {f1(t['median_pen_hand_mm'])} |")
(HERE / "table.md").write_text("\n".join(lines) + "\n")
print("\n".join(lines))
