"""Benchmark of the object library: `python -m second_grasp_jax.objects.bench`.

Measures (wall clock, this process, one core unless --workers says more):
  1. geometry: generating N procedural part-labelled meshes (no files);
  2. dataset: `make_dataset` writing N objects with the cheap collision method
     ("parts": hull per labelled part), files and manifest included;
  3. coacd: CoACD decomposition seconds per object on a subset (it dominates;
     1,000 objects would take too long on a 2-core CPU, so it is measured on a
     subset of every category and reported per object);
  4. import: `import_meshes` on OBJ/STL/PLY files (a third in millimetres).
Writes docs/results/objects.json and docs/benchmarks/objects.md.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import platform
import statistics
import tempfile
import time

import numpy as np


def _hardware() -> dict:
  from second_grasp_jax.hardware import cpu_model  # pylint: disable=g-import-not-at-top
  cpu = cpu_model()
  import os
  hw = dict(cpu=cpu, cpu_count=os.cpu_count(), python=platform.python_version(),
            load_average_1m_at_start=round(os.getloadavg()[0], 2))
  try:
    import jax
    hw["jax_devices"] = [f"{d.platform}:{getattr(d, 'device_kind', '')}" for d in jax.devices()]
  except Exception as e:  # jax is not needed here; record why it is missing
    hw["jax_devices"] = [f"unavailable ({type(e).__name__})"]
  return hw


def bench_geometry(n: int) -> dict:
  from second_grasp_jax.objects import categories as cats
  jobs = [(cats.CATEGORIES[i % len(cats.CATEGORIES)], i) for i in range(n)]
  faces, failed = [], []
  c0, t0 = time.process_time(), time.perf_counter()
  for cat, i in jobs:
    try:
      lm, _ = cats.generate(cat, 1000 + i)
      faces.append(len(lm.faces))
    except Exception as e:  # count it, keep timing the rest
      failed.append(f"{cat} seed {1000 + i}: {e}")
  dt, cpu = time.perf_counter() - t0, time.process_time() - c0
  return dict(n=n, failed=failed, seconds=round(dt, 3), cpu_seconds=round(cpu, 3),
              objects_per_s=round(n / dt, 1),
              faces_mean=round(float(np.mean(faces)), 1), faces_max=int(np.max(faces)))


def bench_dataset(n: int, workers: int) -> dict:
  from second_grasp_jax.objects import categories as cats
  from second_grasp_jax.objects import dataset
  per_cat = max(1, int(np.ceil(n / len(cats.CATEGORIES))))
  with tempfile.TemporaryDirectory() as tmp:
    c0, t0 = time.process_time(), time.perf_counter()
    path = dataset.make_dataset(tmp, per_cat, seed=0, workers=workers,
                                config_overrides={"collision.method": "parts"})
    dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    m = dataset.load_manifest(path)
    t1 = time.perf_counter()
    dataset.make_dataset(tmp, per_cat, seed=0, workers=workers,
                         config_overrides={"collision.method": "parts"})
    resume = time.perf_counter() - t1
    size = sum(p.stat().st_size for p in pathlib.Path(tmp).rglob("*") if p.is_file())
  n_done = len(m.objects)
  return dict(n=n_done, workers=workers, collision_method="parts", seconds=round(dt, 3),
              cpu_seconds_main_process=round(cpu, 3),
              objects_per_s=round(n_done / dt, 1), resume_seconds=round(resume, 3),
              megabytes=round(size / 2 ** 20, 2), skipped=len(m.skipped))


def bench_coacd(per_category: int) -> dict:
  from second_grasp_jax.objects import categories as cats
  from second_grasp_jax.objects import collision as coll
  from second_grasp_jax.objects import dataset
  cfg = dataset.default_config()
  rows, per_cat = [], {}
  for cat in cats.CATEGORIES:
    for i in range(per_category):
      lm, _ = cats.generate(cat, 2000 + i)
      mesh = lm.to_trimesh()
      c0, t0 = time.process_time(), time.perf_counter()
      arrays, method = coll.build_collision(mesh, lm.face_part, cfg.collision, cfg.mass)
      dt, cpu = time.perf_counter() - t0, time.process_time() - c0
      rows.append(dict(category=cat, seconds=dt, cpu_seconds=cpu, method=method,
                       pieces=int((arrays["piece_nverts"] > 0).sum())))
      per_cat.setdefault(cat, []).append(dt)
  secs = [r["seconds"] for r in rows]
  return dict(n=len(rows), seconds_per_object_mean=round(statistics.mean(secs), 3),
              cpu_seconds_per_object_mean=round(statistics.mean(r["cpu_seconds"] for r in rows),
                                                3),
              seconds_per_object_median=round(statistics.median(secs), 3),
              seconds_per_object_max=round(max(secs), 3),
              pieces_mean=round(statistics.mean(r["pieces"] for r in rows), 2),
              fallbacks=sum(r["method"] != "coacd" for r in rows),
              per_category_mean_s={c: round(statistics.mean(v), 3) for c, v in per_cat.items()},
              settings={k: cfg.collision[k] for k in ("threshold", "max_pieces", "resolution",
                                                      "mcts_iterations", "mcts_nodes",
                                                      "mcts_max_depth", "preprocess_mode")})


def bench_import(n: int) -> dict:
  """Imports n OBJ/STL/PLY files (procedural meshes, a third in millimetres)."""
  from second_grasp_jax.objects import categories as cats
  from second_grasp_jax.objects import dataset
  with tempfile.TemporaryDirectory() as tmp:
    src = pathlib.Path(tmp) / "src"
    src.mkdir()
    for i in range(n):
      lm, _ = cats.generate(cats.CATEGORIES[i % len(cats.CATEGORIES)], 3000 + i)
      mesh = lm.to_trimesh()
      if i % 3 == 0:
        mesh.apply_scale(1000.0)
      mesh.export(src / f"m{i:04d}.{('obj', 'stl', 'ply')[i % 3]}")
    c0, t0 = time.process_time(), time.perf_counter()
    path = dataset.import_meshes(src, pathlib.Path(tmp) / "out", seed=0,
                                 config_overrides={"collision.method": "parts"})
    dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    m = dataset.load_manifest(path)
  return dict(n=len(m.objects), skipped=len(m.skipped), collision_method="parts",
              seconds=round(dt, 3), cpu_seconds=round(cpu, 3),
              ms_per_mesh=round(1000 * dt / max(1, n), 1))


def _markdown(res: dict) -> str:
  g, d, c = res["geometry"], res["dataset"], res["coacd"]
  hw = res["hardware"]
  lines = [
      "# Objects benchmark",
      "",
      f"Machine: {hw['cpu']} ({hw['cpu_count']} cores), jax devices {hw['jax_devices']}.",
      f"Command: `{res['command']}`. Single process unless workers > 1. Seconds are wall "
      "clock; CPU seconds of this process are in docs/results/objects.json (on a shared "
      "machine wall clock can exceed CPU time several-fold).",
      "",
      "| measurement | objects | seconds | per object | notes |",
      "|---|---:|---:|---:|---|",
      f"| procedural geometry (mesh + part labels, no files) | {g['n']} | {g['seconds']} | "
      f"{1000 * g['seconds'] / g['n']:.1f} ms | {g['faces_mean']:.0f} faces mean, "
      f"{g['faces_max']} max; {g['cpu_seconds']} CPU s |",
      f"| `make_dataset`, collision=parts (files + manifest) | {d['n']} | {d['seconds']} | "
      f"{1000 * d['seconds'] / d['n']:.1f} ms | workers={d['workers']}, {d['megabytes']} MB; "
      f"resume re-run {d['resume_seconds']} s |",
      f"| CoACD collision (default cheap settings) | {c['n']} | "
      f"{round(c['seconds_per_object_mean'] * c['n'], 2)} | {c['seconds_per_object_mean']} s "
      f"mean, {c['seconds_per_object_median']} s median, {c['seconds_per_object_max']} s max | "
      f"{c['pieces_mean']} pieces mean, {c['fallbacks']} fallbacks; "
      f"{c['cpu_seconds_per_object_mean']} CPU s mean |",
      f"| `import_meshes` OBJ/STL/PLY (1/3 in mm), collision=parts | {res['import']['n']} | "
      f"{res['import']['seconds']} | {res['import']['ms_per_mesh']} ms | load, repair, "
      "normalise, files |",
      "",
      "CoACD seconds per object by category: "
      + ", ".join(f"{k} {v}" for k, v in c["per_category_mean_s"].items()) + ".",
      "",
      f"CoACD settings: {json.dumps(c['settings'])}. Estimated time for 1,000 objects with "
      f"CoACD on one core: {round(c['seconds_per_object_mean'] * 1000 / 60, 1)} min at the "
      f"measured wall clock, {round(c['cpu_seconds_per_object_mean'] * 1000 / 60, 1)} min "
      "of CPU time (an idle core); `--workers` divides it by the cores used. Results are "
      "cached by mesh hash, so re-runs skip it.",
      "",
  ]
  return "\n".join(lines)


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  parser.add_argument("--n", type=int, default=1000, help="objects for the geometry and "
                      "dataset timings")
  parser.add_argument("--coacd-per-category", type=int, default=2,
                      help="instances per category for the CoACD timing")
  parser.add_argument("--workers", type=int, default=1, help="processes for make_dataset")
  parser.add_argument("--quick", action="store_true", help="n=150, 1 CoACD per category")
  parser.add_argument("--out", default=None, help="docs folder (results/, benchmarks/); "
                      "default docs, or runs/bench-quick with --quick")
  parser.add_argument("--markdown-only", action="store_true",
                      help="rewrite the Markdown table from an existing results JSON")
  args = parser.parse_args(argv)
  from second_grasp_jax import io
  out = io.bench_output(args.out, "docs", args.quick)
  if args.markdown_only:
    if not (out / "results" / "objects.json").exists():
      parser.error(f"--markdown-only: no {out / 'results' / 'objects.json'} to rewrite "
                   "the table from; run the benchmark first")
    io.write_text(out / "benchmarks" / "objects.md",
                  _markdown(io.read_json(out / "results" / "objects.json")))
    return 0
  if args.quick:
    args.n, args.coacd_per_category = 150, 1
  command = " ".join(["python -m second_grasp_jax.objects.bench", *(argv or [])])
  res = dict(command=command, hardware=_hardware())
  res["geometry"] = bench_geometry(args.n)
  print("geometry:", json.dumps(res["geometry"]), flush=True)
  res["dataset"] = bench_dataset(args.n, args.workers)
  print("dataset:", json.dumps(res["dataset"]), flush=True)
  res["coacd"] = bench_coacd(args.coacd_per_category)
  print("coacd:", json.dumps(res["coacd"]), flush=True)
  res["import"] = bench_import(30 if args.quick else 100)
  print("import:", json.dumps(res["import"]), flush=True)
  io.write_json(out / "results" / "objects.json", res)
  io.write_text(out / "benchmarks" / "objects.md", _markdown(res))
  print(_markdown(res))
  return 0


if __name__ == "__main__":
  import sys
  raise SystemExit(main(sys.argv[1:]))
