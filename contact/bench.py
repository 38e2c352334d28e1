"""Contact-stage benchmark: renders -> proposals -> masks -> SGCR -> quality.

  python -m second_grasp_jax.contact.bench [--n-per-category 4] [--resolution 256]
      [--quick] [--batch 64] [--box-noise 0.25] [--set sgcr.tau=0.005 ...]

On `n_per_category x 15` procedural objects (`objects.make_dataset`) it measures
- quality against the ground-truth parts (`quality.py`) of the raw proposals,
  after the semantic stage and after full SGCR, for the geometric proposer as is
  and with its boxes perturbed (`--box-noise`: each side moved outwards by up to
  that fraction of the box size and the box shifted, a stand-in for a VLM's loose
  boxes), each for SGCR in its default, main-text form (all top-10 % points are
  seeds, no distance limit) and in the appendix's form (the seeds' connected
  component of largest score, pairs within 0.3 of the object's size);
- CPU seconds per object for each stage (render, proposals + masks, volume grid,
  SGCR), the first object's JIT compile excluded and reported apart;
- SGCR alone, jitted and batched over objects (each with its intents padded to
  `proposals.max_intents`), in objects per second on whatever device JAX has.

Writes `docs/results/contact.json` and `docs/benchmarks/contact.md` (or `--out`).
"""

from __future__ import annotations

import argparse
import functools
import json
import pathlib
import sys
import time

import numpy as np

REPO = pathlib.Path(__file__).resolve().parent.parent


from second_grasp_jax.hardware import cpu_model as _cpu_model  # pylint: disable=g-import-not-at-top


def _device_name() -> str:
  import jax
  d = jax.devices()[0]
  return f"{d.platform}:{getattr(d, 'device_kind', d.platform)}"


def perturb_boxes(intents, rng: np.random.Generator, noise: float, width: int,
                  height: int):
  """Copies of cleaned intents with every box loosened and shifted (VLM-like noise)."""
  out = []
  for intent in intents:
    boxes = {}
    for view, (x0, y0, x1, y1) in intent["boxes"].items():
      w, h = x1 - x0, y1 - y0
      grow = rng.uniform(0, noise, 4) * np.array([w, h, w, h])
      shift = rng.normal(0, noise / 2, 2) * np.array([w, h])
      nx0, ny0 = x0 - grow[0] + shift[0], y0 - grow[1] + shift[1]
      nx1, ny1 = x1 + grow[2] + shift[0], y1 + grow[3] + shift[1]
      nx0, nx1 = np.clip([nx0, nx1], 0, width)
      ny0, ny1 = np.clip([ny0, ny1], 0, height)
      if nx1 - nx0 >= 2 and ny1 - ny0 >= 2:
        boxes[view] = [float(nx0), float(ny0), float(nx1), float(ny1)]
    if boxes:
      out.append(dict(intent, boxes=boxes))
  return out


def _evaluate(record, mesh, intents, result, cfg_q, n_points, sampling_cache):
  from second_grasp_jax.contact import maps, quality
  face_part = np.asarray(record.face_part())
  if record.id not in sampling_cache:
    sampling_cache.clear()
    sampling_cache[record.id] = quality.SurfaceSampling(mesh, face_part,
                                                        cfg_q.iou_samples, cfg_q.seed)
  sampling = sampling_cache[record.id]
  radius = cfg_q.radius_factor * float(np.sqrt(mesh.area / n_points))
  rows = {"name": [], "overlap": []}
  for k, intent in enumerate(intents):
    row = {key: result[key][k] for key in maps.ROW_KEYS}
    raw_faces = row["face"][row["valid_raw"]]
    for rule in rows:
      part, how = quality.match_part(intent["part"], record.part_names, raw_faces,
                                     face_part, rule)
      entry = {"object_id": record.id, "part": intent["part"], "match": how,
               "gt_part": record.part_names[part] if part >= 0 else None}
      if part >= 0:
        entry.update(quality.evaluate_row(row, part, face_part, sampling, radius))
      rows[rule].append(entry)
  return rows


def _batched_throughput(samples, cfg, batch: int, repeats: int = 3) -> dict:
  """Objects/s of SGCR alone, jitted and vmapped over a batch of objects."""
  import jax
  import jax.numpy as jnp
  from second_grasp_jax.contact import maps, sgcr
  params = sgcr.params_from_config(cfg.sgcr)
  per_intent = sgcr.SgcrInputs(mask=0, confidence=0, box_area=0, depth=None, K=None,
                               world_to_cam=None, cam_to_world=None, normals=None,
                               volume=None)
  one_object = jax.vmap(functools.partial(sgcr.sgcr, params=params),
                        in_axes=(per_intent, 0))
  run = jax.jit(jax.vmap(one_object))
  chosen = [samples[i % len(samples)] for i in range(batch)]
  inputs = jax.tree.map(lambda *xs: jnp.stack(xs), *chosen)
  keys = jax.random.split(jax.random.key(0), batch * cfg.proposals.max_intents)
  keys = keys.reshape((batch, cfg.proposals.max_intents) + keys.shape[1:])
  t0 = time.perf_counter()
  jax.block_until_ready(run(inputs, keys))
  compile_s = time.perf_counter() - t0
  times = []
  for _ in range(repeats):
    t0 = time.perf_counter()
    jax.block_until_ready(run(inputs, keys))
    times.append(time.perf_counter() - t0)
  best = min(times)
  return {"device": _device_name(), "batch_objects": batch,
          "intents_per_object": cfg.proposals.max_intents,
          "seconds_per_batch": best, "compile_s": compile_s,
          "objects_per_s": batch / best,
          "rows_per_s": batch * cfg.proposals.max_intents / best,
          "repeats": repeats}


def run_bench(n_per_category: int, resolution: int, work_dir: pathlib.Path,
              batch: int, box_noise: float, overrides=(), seed: int = 0) -> dict:
  import jax
  from second_grasp_jax import config as config_lib
  from second_grasp_jax import io, objects
  from second_grasp_jax.contact import maps, proposals, quality, render, segment
  from second_grasp_jax.progress import progress, warn

  cfg = config_lib.apply_overrides(maps.default_config(), list(overrides))
  appendix_cfg = config_lib.apply_overrides(
      cfg, ["sgcr.seed_component=largest", "sgcr.pair_max_distance=0.3"])
  cfg_q = quality.default_config()
  n_points = cfg.sgcr.num_points

  t0 = time.perf_counter()
  objects.make_dataset(work_dir / "objects", n_per_category, seed=seed,
                       config_overrides={"collision.method": "hull"})
  t_objects = time.perf_counter() - t0
  rcfg = render.default_config()
  rcfg.width = rcfg.height = resolution
  rcfg.write_png = False
  render_manifest = io.read_json(render.render_dataset(work_dir / "objects",
                                                       work_dir / "renders", rcfg))
  records = {r.id: r for r in objects.load_manifest(work_dir / "objects").objects}

  # Render timing on a few objects, in process (the dataset call may have reused
  # renders made earlier).
  render_times = []
  for object_id in list(render_manifest["rendered"])[:5]:
    record = records[object_id]
    mesh = record.load_mesh()
    t0 = time.perf_counter()
    render.render_views(mesh, record.face_part(), rcfg, object_id)
    render_times.append(time.perf_counter() - t0)

  pcfg = config_lib.from_dict(cfg.proposals.to_dict())
  proposer = proposals.make_proposer(pcfg)
  segmenter = segment.make_segmenter(pcfg.segment)
  rng = np.random.default_rng(seed)
  noisy = f"geometric_box_noise_{box_noise:g}"
  conditions = {"geometric": cfg, "geometric_appendix_seeds": appendix_cfg}
  if box_noise > 0:
    conditions[noisy] = cfg
    conditions[noisy + "_appendix_seeds"] = appendix_cfg
  rows = {c: {"name": [], "overlap": []} for c in conditions}
  timings = {"propose_segment_s": [], "volume_s": [], "sgcr_s": []}
  first_sgcr_s, skipped, samples = None, [], []
  cache: dict = {}
  for n, object_id in enumerate(progress(render_manifest["rendered"], "contact bench",
                                         unit="obj")):
    record = records[object_id]
    try:
      views = render.load_views(work_dir / "renders" / object_id)
      mesh = record.load_mesh()
      t0 = time.perf_counter()
      intents, masks, conf = proposals.propose_and_segment(
          record, views, pcfg, proposer=proposer, segmenter=segmenter)
      timings["propose_segment_s"].append(time.perf_counter() - t0)
      if not intents:
        raise ValueError("no valid grasp intent")
      inputs = {"geometric": (intents, masks, conf),
                "geometric_appendix_seeds": (intents, masks, conf)}
      if box_noise > 0:
        h, w = views["depth"].shape[1:]
        loose = perturb_boxes(intents, rng, box_noise, w, h)
        inputs[noisy] = (loose, segmenter.segment_intents(views, loose),
                         proposals.confidences_array(loose))
        inputs[noisy + "_appendix_seeds"] = inputs[noisy]
      key = jax.random.fold_in(jax.random.key(seed), n)
      for cond, ccfg in conditions.items():
        its, m, c = inputs[cond]
        if not its:
          continue
        result = maps.run_sgcr_object(mesh, views, its, m, c, ccfg, key)
        if cond == "geometric":
          t = result["timings"]
          timings["volume_s"].append(t["volume_s"])
          if first_sgcr_s is None:
            first_sgcr_s = t["sgcr_s"]  # includes the JIT compile
          else:
            timings["sgcr_s"].append(t["sgcr_s"])
          if len(samples) < batch:
            k_max = cfg.proposals.max_intents
            pm, pc, pb = maps.pad_intents(masks, conf, maps._box_areas(intents), k_max)
            samples.append(maps.object_inputs(mesh, views, pm, pc, pb, cfg.sgcr)[0])
        got = _evaluate(record, mesh, its, result, cfg_q, n_points, cache)
        for rule in got:
          rows[cond][rule].extend(got[rule])
    except Exception as e:  # one bad object never kills the benchmark
      warn(f"contact bench: skipping {object_id!r}: {type(e).__name__}: {e}")
      skipped.append({"id": object_id, "reason": f"{type(e).__name__}: {e}"})

  n_objects = len(render_manifest["rendered"]) - len(skipped)
  mean = {k: float(np.mean(v)) if v else float("nan") for k, v in timings.items()}
  mean["render_s"] = float(np.mean(render_times)) if render_times else float("nan")
  total = sum(mean[k] for k in ("render_s", "propose_segment_s", "volume_s", "sgcr_s"))
  quality_out = {}
  for cond, by_rule in rows.items():
    quality_out[cond] = {rule: quality.summarize(r) for rule, r in by_rule.items()}
  main = quality_out["geometric"]["name"]["summary"]
  throughput = _batched_throughput(samples, cfg, batch) if samples else {}
  device = throughput.get("device", _device_name())
  result = {
      "objects": n_objects,
      "rows": len(rows["geometric"]["name"]),
      "raw": main["raw"], "semantic": main["semantic"], "sgcr": main["sgcr"],
      "match_rule": "name, else largest overlap (quality.py)",
      "quality": quality_out,
      "cpu_s_per_object": total,
      "cpu_breakdown_s": mean,
      "sgcr_first_object_with_compile_s": first_sgcr_s,
      "objects_make_s": t_objects,
      "sgcr_batched": {device: throughput},
      "gpu_objects_per_s": (throughput.get("objects_per_s")
                            if device.startswith("gpu") else None),
      "hardware": {"cpu": _cpu_model(), "cpu_count": _cpu_count(),
                   "jax_devices": [str(d) for d in jax.devices()],
                   "jax": jax.__version__, "python": sys.version.split()[0]},
      "settings": {"n_per_category": n_per_category, "resolution": resolution,
                   "box_noise": box_noise, "batch": batch, "seed": seed,
                   "overrides": list(overrides), "sgcr": cfg.sgcr.to_dict(),
                   "proposals_backend": cfg.proposals.backend,
                   "segment_backend": cfg.proposals.segment.backend},
      "skipped": skipped,
  }
  return result


def _cpu_count() -> int:
  import os
  return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
      os.cpu_count() or 0)


def keep_other_devices(result: dict, previous: dict | None) -> dict:
  """`result` with the batched-SGCR rows of devices it did not measure taken
  from `previous` (an earlier contact.json), so a CPU rerun keeps a GPU row.

  A kept row gets a `source` note when it has none; `gpu_objects_per_s` comes
  from the kept GPU row when this run measured no GPU. Each row records its
  own batch size; rows of other settings are kept as they are.
  """
  out = dict(result, sgcr_batched=dict(result["sgcr_batched"]))
  for dev, t in ((previous or {}).get("sgcr_batched") or {}).items():
    if not out["sgcr_batched"].get(dev) and t:  # unmeasured, or failed this run
      out["sgcr_batched"][dev] = dict(
          t, source=t.get("source", "kept from an earlier run of this bench"))
      if out.get("gpu_objects_per_s") is None and dev.startswith("gpu"):
        out["gpu_objects_per_s"] = t["objects_per_s"]
  return out


def markdown(result: dict) -> str:
  """The benchmark table (docs/benchmarks/contact.md)."""
  hw = result["hardware"]
  s = result["settings"]
  lines = [
      "# Contact maps: proposals, SGCR, quality",
      "",
      f"Machine: {hw['cpu']} ({hw['cpu_count']} cores), JAX devices "
      f"{', '.join(hw['jax_devices'])}. Command: `python -m "
      f"second_grasp_jax.contact.bench --n-per-category {s['n_per_category']} "
      f"--resolution {s['resolution']} --box-noise {s['box_noise']:g}"
      f" --batch {s['batch']}`. {result['objects']} objects, {result['rows']} "
      f"(object, intent) rows; proposals `{s['proposals_backend']}`, masks "
      f"`{s['segment_backend']}`.",
      "",
      "Quality against the ground-truth parts (means over rows; precision = share "
      "of points on the matched part, IoU with the part's surface on a dense "
      "surface sampling, components of a radius graph; see contact/quality.py):",
      "",
      "| condition | match | stage | precision | IoU | components |",
      "|---|---|---|---|---|---|",
  ]
  for cond, by_rule in result["quality"].items():
    for rule, q in by_rule.items():
      for stage, v in q["summary"].items():
        lines.append(f"| {cond} | {rule} | {stage} | {v['precision']:.3f} | "
                     f"{v['iou']:.3f} | {v['components']:.2f} |")
  b = result["cpu_breakdown_s"]
  lines += [
      "",
      f"CPU seconds per object (mean): render {b['render_s']:.3f}, proposals + "
      f"masks {b['propose_segment_s']:.3f}, volume grid {b['volume_s']:.3f}, SGCR "
      f"{b['sgcr_s']:.3f} (all intents, padded); end to end "
      f"**{result['cpu_s_per_object']:.2f} s/object** (first object's SGCR with "
      f"JIT compile: {result['sgcr_first_object_with_compile_s']:.1f} s).",
      "",
      "SGCR alone, jitted and batched over objects:",
      "",
      "| device | batch (objects) | objects/s | (object, intent) rows/s | compile s |",
      "|---|---|---|---|---|",
  ]
  for dev, t in result["sgcr_batched"].items():
    if t:
      lines.append(f"| {dev} | {t['batch_objects']} | {t['objects_per_s']:.1f} | "
                   f"{t['rows_per_s']:.1f} | {t['compile_s']:.1f} |")
  kept = [(dev, t["source"]) for dev, t in result["sgcr_batched"].items()
          if t and t.get("source")]
  if kept:
    lines.append("")
    lines += [f"- `{dev}` (not this run): {src}." for dev, src in kept]
  if result.get("gpu_objects_per_s"):
    lines += ["", f"Target: at least 50 objects/s on one H100; batched SGCR gives "
              f"{result['gpu_objects_per_s']:.0f} on the GPU row."]
  q = result["quality"]["geometric"]["name"]["summary"]
  lines += [
      "",
      "Notes (why SGCR gains little precision here):",
      "",
      f"- Full SGCR vs raw precision (geometric proposer, name rule): "
      f"{q['sgcr']['precision']:.3f} vs {q['raw']['precision']:.3f}. The geometric "
      "proposer boxes the pixels of a 3D part cut, so its errors are the same in "
      "every view (the cross-view check cannot flag them) and, in the rows we "
      "inspected, lie on the "
      "same convex piece as the right region (a cut at the wrong height of a "
      "cylinder), where every segment stays inside the object and the "
      "local-convexity test keeps them. SGCR removes leakage that is inconsistent "
      "across views or geometrically separated from the seeds, which is what the "
      "loose-box condition adds (per-view, independent box noise).",
      "- `semantic` is the set S_norm >= `sgcr.semantic_threshold` (0.5), reported "
      "to show how selective the cross-view scores are; SGCR itself does not "
      "threshold them (its candidates are all lifted points).",
      "- `*_appendix_seeds`: seeds = their connected component of largest score, "
      "pairs within 0.3 of the object's size (the appendix's wording): fewer "
      "components, lower IoU.",
      "- GPU figures come from the same command on a GPU machine (the JSON's "
      "`sgcr_batched` is keyed by device; a rerun keeps the other devices' rows).",
      "",
      "How the geometric proposer's part names match the ground-truth parts "
      "(`scripts/part_names.py`): docs/benchmarks/part_names.md.",
  ]
  return "\n".join(lines) + "\n"


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(
      prog="python -m second_grasp_jax.contact.bench",
      description="Contact-map benchmark (quality vs ground truth, CPU time per "
      "object, batched SGCR throughput); writes docs/results/contact.json and "
      "docs/benchmarks/contact.md.")
  parser.add_argument("--n-per-category", type=int, default=4,
                      help="objects per category (15 categories); default 4 = 60")
  parser.add_argument("--resolution", type=int, default=256, help="render size")
  parser.add_argument("--batch", type=int, default=64,
                      help="objects per batch for the batched SGCR throughput")
  parser.add_argument("--box-noise", type=float, default=0.25,
                      help="box perturbation of the noisy condition (0: off)")
  parser.add_argument("--quick", action="store_true",
                      help="1 object per category, 128 px, batch 16")
  parser.add_argument("--work-dir", default=None,
                      help="where objects/renders go (default runs/bench-contact)")
  parser.add_argument("--out", default=None,
                      help="results JSON (default docs/results/contact.json; "
                      "--quick: runs/bench-quick/results/)")
  parser.add_argument("--md", default=None,
                      help="Markdown table (default docs/benchmarks/contact.md)")
  parser.add_argument("--set", dest="overrides", action="append", default=[],
                      metavar="KEY=VALUE", help="contact config override (maps.py)")
  args = parser.parse_args(argv)
  if args.quick:
    args.n_per_category, args.resolution, args.batch = 1, 128, 16
  from second_grasp_jax import io
  work = pathlib.Path(args.work_dir or REPO / "runs" / "bench-contact" /
                      f"n{args.n_per_category}_r{args.resolution}")
  result = run_bench(args.n_per_category, args.resolution, work, args.batch,
                     args.box_noise, args.overrides)
  out = io.bench_output(args.out, "docs/results/contact.json", args.quick, REPO)
  md = io.bench_output(args.md, "docs/benchmarks/contact.md", args.quick, REPO)
  previous = None
  if out.exists():
    try:
      previous = json.loads(out.read_text())
    except (OSError, ValueError) as e:  # the new results still get written
      print(f"warning: {out} unreadable ({e}); other devices' rows not kept")
  result = keep_other_devices(result, previous)
  io.write_json(out, result)
  io.write_text(md, markdown(result))
  print(markdown(result))
  print(f"wrote {out} and {md}")
  return 0


if __name__ == "__main__":
  sys.exit(main())
