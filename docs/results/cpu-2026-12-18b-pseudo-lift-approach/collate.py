"""Writes table.md beside this file from the variants' pseudo_pose_lift.json.

Usage: python3 docs/results/cpu-2026-12-18b-pseudo-lift-approach/collate.py
"""
import json
import pathlib

HERE = pathlib.Path(__file__).resolve().parent
VARIANTS = ["default", "approach_0.06", "approach_0.10", "preshape_0.5", "preshape_1.0",
            "lift_2.5s_0.2m", "tip_offset_0.005", "tip_offset_0.01", "sdf_pushout",
            "opt_cone_elliptic", "opt_elliptic_impratio10"]
HANDLES = ("mug:handle", "kettle:handle", "pan:handle")

lines = ["| variant | lifted % | mug, kettle, pan handles lifted | rose >= 5 cm, hand not on it % "
         "| pushed >= 2 cm % | knocked over or off % | >= 2 fingertips on it, closed % "
         "| fingertip geoms > 5 mm inside % | other hand geoms > 5 mm inside % "
         "| median deepest, fingertip / other (mm) |",
         "|---|---|---|---|---|---|---|---|---|---|"]
for v in VARIANTS:
  f = HERE / v / "pseudo_pose_lift.json"
  if not f.exists():
    continue
  j = json.loads(f.read_text())
  t, g, rows = j["overall"], j["groups"], j["rows"]
  handles = sum(g[k]["lifted"] for k in HANDLES if k in g)
  handle_rows = sum(g[k]["rows"] for k in HANDLES if k in g)
  loose = 100.0 * sum(r["finite"] and r["rise_m"] >= 0.05 and not r["held"] for r in rows) / len(rows)
  lines.append(f"| {v} | {t['lifted_pct']:.1f} | {handles} of {handle_rows} | {loose:.1f} | {t['pushed_pct']:.1f} "
               f"| {t['fell_pct']:.1f} | {t['closed_on_object_pct']:.1f} "
               f"| {t['pen_tip_over_5mm_pct']:.1f} | {t['pen_hand_over_5mm_pct']:.1f} "
               f"| {t['median_pen_tip_mm']:.1f} / {t['median_pen_hand_mm']:.1f} |")
(HERE / "table.md").write_text("\n".join(lines) + "\n")
print("\n".join(lines))
