"""IK benchmark: the paper's pseudo-pose table (time, Cov.@2/5mm at 1/3/12/50
iterations, Shadow and Allegro), batched throughput, and mink on the same targets.

    python -m second_grasp_jax.ik.bench            # 100 objects
    python -m second_grasp_jax.ik.bench --quick    # 20 objects, smaller batches

Objects come from `second_grasp_jax.objects.make_dataset` (procedural, part
labelled; collision "hull" to keep it fast), one contact map per object sampled
from one labelled part (`regions.region_map` with a face mask: a stand-in for
SGCR maps). `--maps DIR --objects-dir DIR` uses an existing contact_maps.npz (and
the objects its rows refer to) instead. Writes docs/results/ik.json and
docs/benchmarks/ik.md; prints the figures.

s_per_pose is the wall time of one batched call over all rows divided by the rows
(after compilation), on the default JAX device; poses/s figures use a large batch
of replicated rows. The paper's times are for one pose at a time.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import tempfile
import time

import numpy as np

ITERATIONS = (1, 3, 12, 50)
MINK_DAMPING = (0.01, 0.02, 0.05)  # lambda (m); mink gets lambda^2
SURFACE_TERM_STEP = {"damping": 0.02, "wrist_weight": 1.0}
HANDS = ("shadow", "allegro")
N_POINTS = 512


from second_grasp_jax.hardware import cpu_model as _cpu_model  # pylint: disable=g-import-not-at-top


def _objects(n: int, seed: int, work: pathlib.Path):
  """(names, meshes, face masks or None, source) for n objects."""
  from second_grasp_jax.ik import regions
  try:
    from second_grasp_jax import objects
    from second_grasp_jax.objects import categories
    per = max(1, -(-n // len(categories.CATEGORIES)))
    man = objects.make_dataset(work / "objects", per, seed,
                               config_overrides={"collision.method": "hull"})
    recs = objects.load_manifest(man.parent).objects[:n]
    rng = np.random.default_rng(seed)
    names, meshes, masks = [], [], []
    for r in recs:
      mesh = r.load_mesh()
      fp = r.face_part()
      parts = np.unique(fp[fp >= 0])
      part = int(rng.choice(parts)) if len(parts) else -1
      names.append(f"{r.id}:{r.part_names[part] if part >= 0 else 'all'}")
      meshes.append(mesh)
      masks.append(fp == part if part >= 0 else None)
    return names, meshes, masks, "objects.make_dataset (procedural, part-labelled)"
  except ImportError:
    objs = regions.procedural_meshes(n, seed)
    return ([k for k, _ in objs], [m for _, m in objs], [None] * n,
            "ik.regions.procedural_meshes (objects stage unavailable)")


def _maps(meshes, masks, seed: int):
  from second_grasp_jax.ik import regions
  rng = np.random.default_rng(seed + 1)
  rows = [regions.region_map(m, N_POINTS, rng, face_mask=fm)
          for m, fm in zip(meshes, masks)]
  return {k: np.stack([r[k] for r in rows]) for k in rows[0]}


def _given_maps(maps_dir, objects_dir, n_rows: int):
  """(meshes, maps, source) from an existing contact_maps.npz + objects folder."""
  from second_grasp_jax import io, objects
  if not objects_dir:
    raise ValueError("--maps needs --objects-dir (the meshes the maps refer to)")
  maps = io.read_npz(pathlib.Path(maps_dir) / "contact_maps.npz")
  recs = objects.load_manifest(objects_dir).objects
  rows = np.arange(min(n_rows, len(maps["points"])))
  maps = {k: maps[k][rows] for k in ("points", "normals", "valid", "object_index")}
  cache = {}
  meshes = []
  for i in maps["object_index"]:
    if int(i) not in cache:
      cache[int(i)] = recs[int(i)].load_mesh()
    meshes.append(cache[int(i)])
  return meshes, maps, f"objects in {objects_dir} ({len(cache)} distinct)"


def _timed(fn, *args, repeats: int = 3):
  out = fn(*args)
  out["h"].block_until_ready()          # compile + first run
  best = np.inf
  for _ in range(repeats):
    t = time.perf_counter()
    out = fn(*args)
    out["h"].block_until_ready()
    best = min(best, time.perf_counter() - t)
  return out, best


def throughput(P, N, V, on_gpu: bool, device_kind: str,
               batch: int | None = None, quick: bool = False) -> dict:
  """Poses/s at 12 iterations (Shadow), batched over replicated rows.

  On a GPU both the GPU figure (batch default 65,536) and the CPU figure of the
  same host are measured, and the GPU's at every count of ITERATIONS
  (`gpu_poses_per_s`); on a CPU only the CPU figure (batch default 4,096).

  Args:
    P, N, V: (M, N_POINTS, 3), (M, N_POINTS, 3), (M, N_POINTS) contact maps.
  """
  import jax
  from second_grasp_jax import hands
  from second_grasp_jax.ik import kinematics, solver
  m = len(P)
  params = solver.SolverParams(iterations=12)

  def poses_per_s(fn, rows):
    reps = -(-rows // m)
    bp, bn, bv = (np.concatenate([a] * reps)[:rows] for a in (P, N, V))
    _, t = _timed(fn, bp, bn, bv, repeats=2)
    return rows / t

  out = {}
  cpu_batch = 1024 if quick else 4096
  if on_gpu:
    gb = batch or 65536
    by_it = {}
    for it in ITERATIONS:
      fn = solver.batched_solver(kinematics.load_kinematics("shadow"),
                                 solver.SolverParams(iterations=it))
      by_it[str(it)] = poses_per_s(fn, gb)
      print(f"GPU {device_kind}: {by_it[str(it)]:.0f} poses/s "
            f"(batch {gb}, {it} iterations, shadow)", flush=True)
    out.update(gpu_poses_per_s_12=by_it["12"], gpu_poses_per_s=by_it,
               gpu_batch=gb, gpu_device=device_kind)
    with jax.default_device(jax.devices("cpu")[0]):
      # A fresh model whose arrays live on the CPU, so nothing crosses devices.
      cpu_kin = kinematics.make_kinematics(hands.load("shadow"))
      fn = solver.batched_solver.__wrapped__(cpu_kin, params)
      out["cpu_poses_per_s_12"] = poses_per_s(fn, cpu_batch)
  else:
    cpu_batch = batch or cpu_batch
    fn = solver.batched_solver(kinematics.load_kinematics("shadow"), params)
    out.update(gpu_poses_per_s_12=None, gpu_device="none (no GPU visible to jax)",
               cpu_poses_per_s_12=poses_per_s(fn, cpu_batch))
  out["cpu_batch"] = cpu_batch
  print(f"CPU: {out['cpu_poses_per_s_12']:.0f} poses/s (12 iterations, shadow)",
        flush=True)
  return out


def run(n_objects: int = 100, quick: bool = False, seed: int = 0,
        mink_rows: int | None = None, throughput_batch: int | None = None,
        n_surface: int = 1024, out_json="docs/results/ik.json",
        out_md="docs/benchmarks/ik.md", maps_dir=None, objects_dir=None,
        throughput_only: bool = False) -> dict:
  import jax
  from second_grasp_jax.ik import kinematics, metrics, solver
  from second_grasp_jax.ik import pipeline as ik_pipeline
  if maps_dir:
    meshes, maps, source = _given_maps(maps_dir, objects_dir, n_objects)
    map_source = f"SGCR contact maps from {maps_dir}"
  else:
    with tempfile.TemporaryDirectory() as tmp:
      names, meshes, masks, source = _objects(n_objects, seed, pathlib.Path(tmp))
    maps = _maps(meshes, masks, seed)
    map_source = ("region sampler on one labelled part per object "
                  f"(ik.regions.region_map, N = {N_POINTS})")
  P, N, V = maps["points"], maps["normals"], maps["valid"]
  m = len(meshes)
  dev = jax.devices()[0]
  on_gpu = dev.platform == "gpu"
  results = {"objects": m, "object_source": source,
             "maps": map_source,
             "device": f"{dev.platform}: {dev.device_kind}", "cpu": _cpu_model(),
             "jax": jax.__version__}
  print(f"{m} objects from {source}; device {results['device']}; CPU {results['cpu']}")
  # Throughput first: it is the quick figure, and the coverage loops below
  # (trimesh, CPU) are what a time limit cuts.
  results.update(throughput(P, N, V, on_gpu, dev.device_kind, throughput_batch, quick))
  mink_rows = m if mink_rows is None else min(mink_rows, m)
  if throughput_only:
    return _throughput_only(results, P, N, V, mink_rows, out_json, out_md)

  variants = {str(it): solver.SolverParams(iterations=it) for it in ITERATIONS}
  # The contact and keep-out terms move the wrist towards the surface; they keep
  # the plain DLS step (damping 0.02, wrist_weight 1), which gives them 12.2 /
  # 15.4 % Cov.@5mm against 7.6 / 8.8 % with the fingertip defaults (0.05, 0.5).
  variants["12+contact"] = solver.SolverParams(
      iterations=12, contact_weight=0.3, contact_points=32, **SURFACE_TERM_STEP)
  variants["12+sdf"] = solver.SolverParams(
      iterations=12, contact_weight=0.3, contact_points=32, keepout_weight=1.0,
      **SURFACE_TERM_STEP)
  # Two phases in the same 12 iterations: 8 surface steps with a heavier contact
  # term (0.5, 64 samples), then 4 fingertip-only LM steps (SolverParams.
  # finish_iterations): the best of a one-off sweep (not kept) of weights,
  # sample counts and splits on the first 30 of these objects.
  variants["12+sdf+finish"] = solver.SolverParams(
      iterations=12, contact_weight=0.5, contact_points=64, keepout_weight=1.0,
      finish_iterations=4, **SURFACE_TERM_STEP)
  variants["12+up"] = solver.SolverParams(
      iterations=12, min_approach_z=ik_pipeline.default_config().min_approach_z)
  t0 = time.perf_counter()
  grids = [metrics.sdf_grid(mesh) for mesh in meshes]
  sdf_args = tuple(np.stack([g[k] for g in grids])
                   for k in ("grid", "origin", "spacing"))
  results["sdf_grid_s_per_object"] = (time.perf_counter() - t0) / m
  ours_12 = {}
  for hand in HANDS:
    results[hand] = {}
    for key, params in variants.items():
      kin = kinematics.load_kinematics(hand, n_contact=params.contact_points)
      if "sdf" in key:
        fn = solver.batched_solver_sdf(kin, params)
        out, t = _timed(fn, P, N, V, *sdf_args, repeats=1 if quick else 3)
      else:
        fn = solver.batched_solver(kin, params)
        out, t = _timed(fn, P, N, V, repeats=1 if quick else 3)
      cov = metrics.coverage_batch(hand, meshes, np.asarray(out["h"]), n_surface)
      res = np.asarray(out["residual"])
      row = {"s_per_pose": t / m, "cov2": cov["cov2"], "cov5": cov["cov5"],
             "inside": cov["inside"], "below_table": cov["below_table"],
             "residual_mm": float(1000 * res.mean()),
             "residual_mm_median": float(1000 * np.median(res))}
      results[hand][key] = row
      if key == "12":
        ours_12[hand] = out
      print(f"{hand:8s} iter {key:10s} {t / m * 1e3:8.3f} ms/pose  "
            f"Cov@2mm {cov['cov2']:5.2f}%  Cov@5mm {cov['cov5']:5.2f}%  "
            f"inside {cov['inside']:5.2f}%  below table {cov['below_table']:5.2f}%  "
            f"residual {row['residual_mm']:.3f} mm",
            flush=True)

  results.update(mink_compare(ours_12["shadow"], P, results, mink_rows=mink_rows))
  if not quick and not maps_dir:
    results["second_object_set"] = second_object_set(SECOND_SET_OBJECTS, seed)
  _write(results, out_json, out_md)
  return results


def mink_compare(ours: dict, P, results: dict | None, mink_rows: int | None = None
                 ) -> dict:
  """mink on the rows of `ours` (same targets, masks and h0), CPU, serial.

  Args:
    ours: our 12-iteration Shadow solve ("h0", "masks", "residual") of k rows.
    P: (>= k, N_POINTS, 3) the contact points of those rows.
    results: holds cpu_poses_per_s_12 (and gpu_poses_per_s_12 on a GPU host);
      None: residuals only, no throughput ratios.

  Returns:
    mink's figures, ours on the same rows and (with `results`) the throughput
    ratios.
  """
  from second_grasp_jax.ik import kinematics, mink_peer
  k = len(np.asarray(ours["residual"])) if mink_rows is None else mink_rows
  kin = kinematics.load_kinematics("shadow")
  # mink at its best damping of a small sweep (the best differs per object set)
  sweep = {}
  for lam in MINK_DAMPING:
    _, res, dt = mink_peer.solve_rows(
        kin.model, kin.spec.fingertip_sites, np.asarray(ours["h0"])[:k], P[:k],
        np.asarray(ours["masks"])[:k], iterations=12, damping=lam)
    sweep[lam] = (res, dt)
  best = min(sweep, key=lambda lam: float(sweep[lam][0].mean()))
  mres, mdt = sweep[best]
  ours_res = np.asarray(ours["residual"])[:k]
  # Per row: the means are dominated by the few rows where both solvers stop
  # in a local minimum with fingertips off their regions.
  ours_le = float(np.mean(ours_res <= mres + 1e-6))
  out = {"mink": {"s_per_pose": mdt, "residual_mm": float(1000 * mres.mean()),
                  "residual_mm_median": float(1000 * np.median(mres)),
                  "damping": best,
                  "damping_sweep_residual_mm": {
                      str(lam): float(1000 * r.mean()) for lam, (r, _) in sweep.items()},
                  "rows": k, "iterations": 12, "solver": "daqp",
                  "version": "mink 1.3.0", "cpu": _cpu_model()},
         "ours_le_mink_fraction": ours_le,
         "ours_residual_mm": float(1000 * ours_res.mean()),
         "ours_residual_mm_median": float(1000 * np.median(ours_res))}
  line = (f"mink (damping {best}): {mdt * 1e3:.1f} ms/pose, residual "
          f"{1000 * mres.mean():.3f} mm (median {1000 * np.median(mres):.3f}); "
          f"ours on the same rows {out['ours_residual_mm']:.3f} mm (median "
          f"{out['ours_residual_mm_median']:.3f}), ours <= mink + 1 um on "
          f"{100 * ours_le:.0f} % of rows")
  if results is not None:
    # poses/s ratio = our poses/s x mink's seconds per pose
    out["cpu_speedup_vs_mink"] = results["cpu_poses_per_s_12"] * mdt
    gpu = results.get("gpu_poses_per_s_12")
    out["gpu_speedup_vs_mink"] = gpu * mdt if gpu else None
    line += (f"; throughput ratio CPU {out['cpu_speedup_vs_mink']:.0f}x"
             + (f", GPU {out['gpu_speedup_vs_mink']:.0f}x" if gpu else ""))
  print(line, flush=True)
  return out


SECOND_SET_OBJECTS = 30


def second_object_set(n: int, seed: int) -> dict:
  """Our 12-iteration residual against mink's on a second procedural set.

  `_objects(n, seed)` with n = 30 draws other instances than the main set's
  first rows (its per-category count differs), so the comparison is not tuned
  to one set. CPU, every row.
  """
  from second_grasp_jax.ik import kinematics, solver
  with tempfile.TemporaryDirectory() as tmp:
    _, meshes, masks, source = _objects(n, seed, pathlib.Path(tmp))
  maps = _maps(meshes, masks, seed)
  P, N, V = maps["points"], maps["normals"], maps["valid"]
  fn = solver.batched_solver(kinematics.load_kinematics("shadow"),
                             solver.SolverParams(iterations=12))
  out = mink_compare(fn(P, N, V), P, None)
  return {"objects": len(meshes), "object_source": source, "seed": seed,
          "mink": out["mink"], "ours_residual_mm": out["ours_residual_mm"],
          "ours_residual_mm_median": out["ours_residual_mm_median"],
          "ours_le_mink_fraction": out["ours_le_mink_fraction"]}


def _throughput_only(results: dict, P, N, V, k: int, out_json, out_md) -> dict:
  """Throughput and mink on this host only (no coverage loops).

  An existing full table at `out_json` (one with hand rows) gets this host's
  GPU figures merged in (`merge_throughput`) and its Markdown rewritten; else
  the figures are written on their own. They are written before mink runs, so
  a mink failure keeps them.
  """
  from second_grasp_jax import io
  from second_grasp_jax.ik import kinematics, solver
  path = pathlib.Path(out_json)
  full = json.loads(path.read_text()) if path.exists() else None
  if full is not None and not all(h in full for h in HANDS):
    full = None  # an earlier throughput-only file: replaced, not merged

  def save(res):
    if full is None:
      io.write_json(out_json, res)
    else:
      _write(merge_throughput(full, res), out_json, out_md)

  save(results)
  fn = solver.batched_solver(kinematics.load_kinematics("shadow"),
                             solver.SolverParams(iterations=12))
  results.update(mink_compare(fn(P[:k], N[:k], V[:k]), P[:k], results))
  save(results)
  return results


def merge_throughput(full: dict, quick: dict) -> dict:
  """The full table `full` with the GPU throughput of a --throughput-only run.

  The full table's own CPU, mink and residual figures stay (they are what its
  coverage rows were measured with), and its GPU ratio is taken against its own
  mink. The GPU host's figures are kept beside them under "gpu_host" (its CPU
  poses/s, its mink timing and residuals, the ratio against that mink). A run
  without a GPU changes nothing.
  """
  out = dict(full)
  gpu = quick.get("gpu_poses_per_s_12")
  if not gpu:
    return out
  for key in ("gpu_poses_per_s_12", "gpu_poses_per_s", "gpu_batch", "gpu_device"):
    out[key] = quick.get(key)
  mink = full.get("mink") or {}
  out["gpu_speedup_vs_mink"] = gpu * mink["s_per_pose"] if mink else None
  out["gpu_host"] = {k: quick[k] for k in (
      "device", "cpu", "jax", "cpu_poses_per_s_12", "cpu_batch", "mink",
      "ours_residual_mm", "ours_residual_mm_median", "cpu_speedup_vs_mink",
      "gpu_speedup_vs_mink") if k in quick}
  return out

def approach_sweep(maps_dir, objects_dir, values=(-1.0, 0.0, 0.3),
                   hand: str = "shadow", rows: int = 100000) -> list[dict]:
  """Residual, Cov.@5mm and hand points below the table vs `min_approach_z`.

  It runs on an existing contact_maps.npz and its objects, at 12 iterations with
  the fingertip objective, and prints one line per value.
  """
  from second_grasp_jax.ik import kinematics, metrics, solver
  meshes, maps, source = _given_maps(maps_dir, objects_dir, rows)
  P, N, V = maps["points"], maps["normals"], maps["valid"]
  print(f"{len(meshes)} rows from {source}, hand {hand}")
  kin = kinematics.load_kinematics(hand)
  out_rows = []
  for mz in values:
    fn = solver.batched_solver(kin, solver.SolverParams(iterations=12,
                                                        min_approach_z=float(mz)))
    out = fn(P, N, V)
    cov = metrics.coverage_batch(hand, meshes, np.asarray(out["h"]))
    res = 1000 * np.asarray(out["residual"])
    row = {"min_approach_z": float(mz), "rows": len(meshes),
           "residual_mm": float(res.mean()), "residual_mm_median": float(np.median(res)),
           "cov5": cov["cov5"], "inside": cov["inside"],
           "below_table": cov["below_table"],
           "rows_with_points_below_table": float(100 * np.mean(
               [r["below_table"] > 0 for r in cov["per_row"]]))}
    out_rows.append(row)
    print(f"min_approach_z {mz:+.1f}: residual {row['residual_mm']:.3f} mm mean / "
          f"{row['residual_mm_median']:.3f} median, Cov@5mm {row['cov5']:.2f}%, "
          f"inside {row['inside']:.2f}%, below table {row['below_table']:.2f}% of "
          f"points, rows with points below {row['rows_with_points_below_table']:.1f}%",
          flush=True)
  return out_rows


def _fmt_pct(v) -> str:
  return "n/a" if v is None else f"{v:.2f}"


def _write(results: dict, out_json, out_md) -> None:
  from second_grasp_jax import io
  io.write_json(out_json, results)
  lines = [
      "# IK pseudo poses (stage 4)",
      "",
      f"Produced by `python -m second_grasp_jax.ik.bench` on {results['device']} "
      f"(CPU: {results['cpu']}, jax {results['jax']}); {results['objects']} objects "
      f"from {results['object_source']}; maps: {results['maps']}.",
      "Times are batched (one call over all rows / rows). Paper (Shadow, "
      "DexGraspNet, one pose at a time): 12 iterations 0.187 s/pose, Cov.@2mm "
      "3.78 %, Cov.@5mm 15.11 %.",
      "",
      "| hand | iterations | s/pose | Cov.@2mm (%) | Cov.@5mm (%) | inside >5mm (%) "
      "| below table (%) | residual (mm, mean / median) |",
      "|---|---|---|---|---|---|---|---|",
  ]
  for hand in HANDS:
    for key, r in results[hand].items():
      lines.append(f"| {hand} | {key} | {r['s_per_pose']:.2e} | {r['cov2']:.2f} | "
                   f"{r['cov5']:.2f} | {r['inside']:.2f} | "
                   f"{_fmt_pct(r.get('below_table'))} | {r['residual_mm']:.3f} / "
                   f"{r['residual_mm_median']:.3f} |")
  mk = results["mink"]
  gpu = results["gpu_poses_per_s_12"]
  lines += [
      "",
      "`12+contact`: 12 iterations with the optional inner-surface contact term "
      "against the contact map's tangent planes (contact_weight 0.3, 32 samples; "
      "damping 0.02 and wrist_weight 1, the plain DLS step, instead of the "
      "fingertip defaults 0.05 / 0.5). "
      "`12+sdf`: the same term and a palm keep-out (keepout_weight 1) against a "
      "24^3 object signed-distance grid (`metrics.sdf_grid`, "
      f"{results.get('sdf_grid_s_per_object', 0):.2f} s per object, not "
      "included in s/pose). Neither is the paper's objective (fingertips only). "
      "`12+sdf+finish`: 8 iterations of the `12+sdf` rows with contact_weight 0.5 "
      "and 64 samples, then 4 of the paper's fingertip-only steps (LM, damping "
      "0.05, wrist_weight 0.5; `SolverParams.finish_iterations`): the enveloping "
      "pose of the surface terms with the fingertips pulled back onto their "
      "regions. "
      "`12+up`: the fingertip objective with approach normals kept at least "
      "17 degrees above horizontal (min_approach_z 0.3, the pipeline's default).",
      "",
      "| throughput, 12 iterations, Shadow | poses/s |",
      "|---|---|",
      f"| GPU ({results['gpu_device']}) | "
      f"{'%.0f' % gpu if gpu else 'not measured here'} |",
      f"| CPU ({results['cpu']}, batch {results['cpu_batch']}) | "
      f"{results['cpu_poses_per_s_12']:.0f} |",
      "",
  ]
  by_it = results.get("gpu_poses_per_s")
  if by_it:
    lines += [
        f"GPU poses/s by iterations (batch {results.get('gpu_batch')}): "
        + ", ".join(f"{k}: {by_it[k]:.0f}" for k in sorted(by_it, key=int)) + ".",
        "",
    ]
  lines += [
      f"mink 1.3.0 (daqp, same targets, masks and h0, 12 iterations, "
      f"damping {mk.get('damping', 0.02)} (its best of {list(MINK_DAMPING)}), "
      f"{mk['rows']} rows, CPU, serial, one warm-up row untimed): "
      f"{mk['s_per_pose'] * 1e3:.1f} ms/pose, "
      f"residual {mk['residual_mm']:.3f} mm mean / {mk['residual_mm_median']:.3f} "
      f"median; ours on the same rows {results['ours_residual_mm']:.3f} / "
      f"{results['ours_residual_mm_median']:.3f} mm, ours <= mink + 1 um on "
      f"{100 * results.get('ours_le_mink_fraction', float('nan')):.0f} % of the "
      "rows; CPU throughput ratio "
      f"{results['cpu_speedup_vs_mink']:.0f}x"
      + (f", GPU throughput ratio {results['gpu_speedup_vs_mink']:.0f}x (GPU "
         "poses/s x this mink's s/pose)." if results.get("gpu_speedup_vs_mink")
         else "."),
      "",
  ]
  second = results.get("second_object_set")
  if second:
    sm = second["mink"]
    lines += [
        f"Second object set ({second['objects']} objects, "
        f"{second.get('object_source', '')}, seed {second.get('seed')}; "
        f"{second.get('device', results['device'])}): mink (damping "
        f"{sm.get('damping')}) residual {sm['residual_mm']:.3f} mm mean on "
        f"{sm['rows']} rows against ours {second['ours_residual_mm']:.3f} mm"
        + (f"; ours <= mink + 1 um on {100 * second['ours_le_mink_fraction']:.0f} %"
           " of the rows." if "ours_le_mink_fraction" in second else "."),
        "",
    ]
  host = results.get("gpu_host")
  if gpu and host and "mink" in host:
    hm = host["mink"]
    lines += [
        f"GPU host ({host['device']}; CPU {host['cpu']}, jax {host['jax']}), "
        f"`--throughput-only` run: mink there {hm['s_per_pose'] * 1e3:.1f} ms/pose "
        f"on {hm['rows']} rows, residual {hm['residual_mm']:.3f} mm against ours "
        f"{host['ours_residual_mm']:.3f} mm on the same rows; GPU throughput "
        f"ratio {gpu * hm['s_per_pose']:.0f}x against that mink, CPU "
        f"{host['cpu_poses_per_s_12']:.0f} poses/s there."
        + (f" ({host['note']}.)" if host.get("note") else ""),
        "",
    ]
  elif gpu and host:
    lines += [
        f"GPU host ({host['device']}; CPU {host['cpu']}, jax {host['jax']}), "
        f"`--throughput-only` run: CPU {host['cpu_poses_per_s_12']:.0f} poses/s "
        "there; mink did not run there."
        + (f" ({host['note']}.)" if host.get("note") else ""),
        "",
    ]
  from second_grasp_jax import io as io_lib
  io_lib.write_text(out_md, "\n".join(lines))


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  p.add_argument("--quick", action="store_true",
                 help="20 objects, 10 mink rows, CPU batch 1024")
  p.add_argument("--objects", type=int, default=None, help="number of objects")
  p.add_argument("--mink-rows", type=int, default=None)
  p.add_argument("--batch", type=int, default=None,
                 help="throughput batch (default 4096 CPU, 65536 GPU)")
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--maps", default=None,
                 help="use this folder's contact_maps.npz (first --objects rows)")
  p.add_argument("--objects-dir", default=None,
                 help="objects folder (manifest.json) the --maps rows refer to")
  p.add_argument("--approach-sweep", type=float, nargs="*", default=None,
                 metavar="MIN_Z", help="with --maps/--objects-dir: residual, "
                 "coverage and points below the table per min_approach_z value "
                 "(default -1 0 0.3); prints only")
  p.add_argument("--throughput-only", action="store_true",
                 help="only poses/s at 12 iterations and mink on this host; "
                 "merged into an existing full --json table (and --md)")
  p.add_argument("--json", default=None,
                 help="default docs/results/ik.json (--quick: runs/bench-quick/)")
  p.add_argument("--md", default=None, help="default docs/benchmarks/ik.md")
  a = p.parse_args(argv)
  if a.approach_sweep is not None:
    if not (a.maps and a.objects_dir):
      p.error("--approach-sweep needs --maps and --objects-dir")
    approach_sweep(a.maps, a.objects_dir, a.approach_sweep or (-1.0, 0.0, 0.3),
                   rows=a.objects or 100000)
    return 0
  n = a.objects or (20 if a.quick else 100)
  from second_grasp_jax import io
  a.json = io.bench_output(a.json, "docs/results/ik.json", a.quick)
  a.md = io.bench_output(a.md, "docs/benchmarks/ik.md", a.quick)
  run(n_objects=n, quick=a.quick, seed=a.seed,
      mink_rows=a.mink_rows or (10 if a.quick else None), throughput_batch=a.batch,
      out_json=a.json, out_md=a.md, maps_dir=a.maps, objects_dir=a.objects_dir,
      throughput_only=a.throughput_only)
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
