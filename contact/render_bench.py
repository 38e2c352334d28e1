"""Benchmark: four-view renders, geometric proposals and GrabCut masks per object.

    python -m second_grasp_jax.contact.render_bench [--quick] [--n N] [--size S]

Objects come from the procedural generator (`objects.categories.generate`,
cycling through the categories with increasing seeds; no collision geometry is
built, so only this stage is timed). Per object it times the ray-cast render of
the four views, the geometric proposer and the masks (GrabCut, with its fallback
rate), and scores the proposer's parts against the ground-truth labels (mean
over ground-truth parts of the best area IoU with any part of its
segmentation, parts it does not propose for lying on the table included). The
issue asks for 1,000 objects: the measured per-object time is extrapolated to 1,000
and the JSON says so. Writes docs/results/render.json and
docs/benchmarks/render.md.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import platform
import time

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]


from second_grasp_jax.hardware import cpu_model as _cpu_model  # pylint: disable=g-import-not-at-top


def _hardware() -> dict:
  import os
  info = {"cpu": _cpu_model(), "cpu_count": os.cpu_count(),
          "python": platform.python_version(),
          # Other jobs share the CPU: the 1-minute load says how busy it was.
          "load_average_1min_at_end": os.getloadavg()[0]}
  try:
    import jax
    info["jax_devices"] = [str(d) for d in jax.devices()]
  except Exception as e:  # jax is not needed by this stage's CPU work
    info["jax_devices"] = [f"unavailable: {e}"]
  return info


def _objects(n: int):
  from second_grasp_jax.objects import categories
  cats = list(categories.CATEGORIES)
  for k in range(n):
    cat = cats[k % len(cats)]
    mesh, _ = categories.generate(cat, 1000 + k // len(cats))
    yield f"{cat}_{k // len(cats):04d}", mesh.to_trimesh(), np.asarray(mesh.face_part)


def _best_iou(areas, gt, seg) -> list[float]:
  out = []
  for g in np.unique(gt[gt >= 0]):
    best = 0.0
    for k in np.unique(seg):
      union = areas[(gt == g) | (seg == k)].sum()
      best = max(best, areas[(gt == g) & (seg == k)].sum() / union if union else 0.0)
    out.append(best)
  return out


def run(n: int, size: int) -> dict:
  from second_grasp_jax import config as config_lib
  from second_grasp_jax.contact import proposals, proposer_geometric, render, segment
  rcfg = config_lib.apply_overrides(render.default_config(),
                                    {"width": size, "height": size})
  pcfg = proposals.default_config()
  proposer = proposer_geometric.GeometricProposer(pcfg)
  segmenter = segment.GrabCutSegmenter(pcfg.segment)
  t_render, t_prop, t_mask, ious, n_intents, n_masks = [], [], [], [], [], 0
  first = None
  for oid, mesh, face_part in _objects(n):
    t0 = time.perf_counter()
    views = render.render_views(mesh, face_part, rcfg, object_id=oid)
    t1 = time.perf_counter()
    proposal = proposer.propose(oid, views, mesh)
    t2 = time.perf_counter()
    masks = segmenter.segment_intents(views, proposal["intents"])
    t3 = time.perf_counter()
    if first is None:
      first = t1 - t0  # includes Embree scene build warm-up for the first mesh
    t_render.append(t1 - t0)
    t_prop.append(t2 - t1)
    t_mask.append(t3 - t2)
    n_intents.append(len(proposal["intents"]))
    n_masks += int(sum(len(i["boxes"]) for i in proposal["intents"]))
    ious += _best_iou(np.asarray(mesh.area_faces), face_part,
                      proposer.last_face_segment)
  per_obj = {"render_4_views_s": float(np.mean(t_render)),
             "geometric_proposer_s": float(np.mean(t_prop)),
             "grabcut_masks_s": float(np.mean(t_mask))}
  total = sum(per_obj.values())
  return {
      "objects": n, "resolution": [size, size], "views": 4,
      "per_object_mean_s": per_obj,
      "per_object_median_s": {"render_4_views_s": float(np.median(t_render)),
                              "geometric_proposer_s": float(np.median(t_prop)),
                              "grabcut_masks_s": float(np.median(t_mask))},
      "first_render_s": first,
      "renders_per_s": 1.0 / per_obj["render_4_views_s"],
      "measured_total_s": float(sum(t_render) + sum(t_prop) + sum(t_mask)),
      "extrapolated_1000_objects_s": {
          "render": 1000 * per_obj["render_4_views_s"],
          "render+propose+masks": 1000 * total,
          "note": f"extrapolated linearly from {n} measured objects, one process"},
      "intents_per_object": float(np.mean(n_intents)),
      "masks": n_masks,
      "grabcut_fallback_rate": segmenter.fallbacks / max(n_masks, 1),
      "geometric_part_iou_mean": float(np.mean(ious)),
      "geometric_part_iou_ge_0.5": float(np.mean(np.asarray(ious) >= 0.5)),
  }


def _markdown(result: dict) -> str:
  hw = result["hardware"]
  lines = ["# Renders, geometric proposals and masks", "",
           f"Command: `{result['command']}`  ",
           f"Machine: {hw['cpu']} ({hw['cpu_count']} cores), single process; "
           f"jax devices {hw['jax_devices']} (not used by this stage); "
           f"1-minute load average at the end {hw['load_average_1min_at_end']:.1f} "
           "(other jobs were sharing the CPU).", "",
           "| resolution | objects | render 4 views (s/obj) | geometric proposer "
           "(s/obj) | GrabCut masks (s/obj) | 1,000 objects, render (s) | 1,000 "
           "objects, all (s) | part IoU (mean best) |",
           "|---|---|---|---|---|---|---|---|"]
  for r in result["runs"]:
    p = r["per_object_mean_s"]
    e = r["extrapolated_1000_objects_s"]
    lines.append(f"| {r['resolution'][0]}x{r['resolution'][1]} | {r['objects']} | "
                 f"{p['render_4_views_s']:.3f} | {p['geometric_proposer_s']:.3f} | "
                 f"{p['grabcut_masks_s']:.3f} | {e['render']:.0f} | "
                 f"{e['render+propose+masks']:.0f} | "
                 f"{r['geometric_part_iou_mean']:.2f} |")
  measured = all(r["objects"] >= 1000 for r in result["runs"])
  lines += ["", ("The 1,000-object figures are per-object means times 1,000 over "
                 "runs of 1,000 objects (measured, not extrapolated)" if measured else
                 "The 1,000-object figures are linear extrapolations of the measured "
                 "per-object means (stated in docs/results/render.json)")
            + "; the render "
            "itself is deterministic Embree ray casting (one ray per pixel). Part "
            "IoU: for each ground-truth part, the best area IoU with any part of "
            "the proposer's segmentation (parts not proposed for lying on the "
            "table included), averaged (labels used only for this score, never "
            "by the proposer). GrabCut fallback rate (box ∩ silhouette used instead): "
            + ", ".join(f"{r['grabcut_fallback_rate']:.0%} at {r['resolution'][0]}"
                        for r in result["runs"]) + "."]
  return "\n".join(lines) + "\n"


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  parser.add_argument("--quick", action="store_true",
                      help="30 objects at 128 and 256 (a minute on 2 CPU cores)")
  parser.add_argument("--n", type=int, default=None, help="objects per resolution")
  parser.add_argument("--sizes", type=int, nargs="+", default=[128, 256])
  parser.add_argument("--out-json", default=None,
                      help="default docs/results/render.json (--quick: runs/bench-quick/)")
  parser.add_argument("--out-md", default=None, help="default docs/benchmarks/render.md")
  args = parser.parse_args(argv)
  n = args.n or (30 if args.quick else 1000)
  from second_grasp_jax import io
  args.out_json = io.bench_output(args.out_json, "docs/results/render.json",
                                  args.quick, REPO)
  args.out_md = io.bench_output(args.out_md, "docs/benchmarks/render.md",
                                args.quick, REPO)
  runs = []
  for size in args.sizes:
    r = run(n, size)
    runs.append(r)
    print(json.dumps({k: r[k] for k in ("resolution", "objects", "per_object_mean_s",
                                        "extrapolated_1000_objects_s",
                                        "geometric_part_iou_mean",
                                        "grabcut_fallback_rate")}), flush=True)
  cmd = "python -m second_grasp_jax.contact.render_bench" + (
      " --quick" if args.quick else "") + (f" --n {args.n}" if args.n else "")
  result = {"stage": "render", "command": cmd, "hardware": _hardware(), "runs": runs,
            "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
  io.write_json(args.out_json, result)
  io.write_text(args.out_md, _markdown(result))
  print(f"wrote {args.out_json} and {args.out_md}")
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
