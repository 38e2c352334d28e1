"""Is there an open-loop grasp that lifts this object? A search in MuJoCo C.

`pseudo_pose_lift.py` asks whether the hand lifts an object from its pseudo
pose. This asks whether it lifts it from *any* pose near there: for each
selected bank row, a cross-entropy search over

  theta = (dx, dy, dz, da, db, dc, squeeze, preshape)

where (dx, dy, dz) m and (da, db, dc) rad are added to the pseudo pose's
wrist (object frame; hinge angles Rx(a) Ry(b) Rz(c)), and `squeeze` and
`preshape` are pseudo_pose_lift's (how far past the pose the fingers close,
and how far they close on the way down). Each sample is one of
pseudo_pose_lift's open-loop rollouts (settle, descend, close, lift) on the
env's collision model of the row, at the row's mass times `--mass-scale`. A
row is "found" when a sample lifts the object `--lifted` m with the hand on
it at the end; the search stops there. A row not found after
`--iterations` x `--population` rollouts says only that this search found
nothing near the pseudo pose: it bounds what an open-loop grasp near the
pseudo pose does, not what a closed-loop policy can do.

Usage: .venv/bin/python scripts/grasp_search.py RUN_DIR OUT_DIR
          [--categories kettle] [--parts handle] [--per-group 4]
          [--population 32] [--iterations 8] [--mass-scale 1.0]
          [--finger-strength 1.0] [--seed 0]
Writes OUT_DIR/grasp_search.{json,md} (atomically); rows are resumed from
OUT_DIR/rows.jsonl, and a changed setting refuses to mix them.
"""
from __future__ import annotations

import argparse
import collections
import json
import pathlib
import sys
import time

import jax
import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import pseudo_pose_lift as ppl  # pylint: disable=wrong-import-position

from second_grasp_jax import io  # pylint: disable=wrong-import-position

# theta's bounds: wrist offsets (m, rad), squeeze (0-3), preshape (0-1)
LOWER = np.array([-0.06, -0.06, -0.06, -0.6, -0.6, -0.6, 0.0, 0.0])
UPPER = np.array([0.06, 0.06, 0.06, 0.6, 0.6, 0.6, 3.0, 1.0])
# the search starts at the pseudo pose with pseudo_pose_lift's default squeeze
START = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.6, 0.0])


def parse_args(argv=None):
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("run_dir", type=pathlib.Path)
  p.add_argument("out_dir", type=pathlib.Path)
  p.add_argument("--hand", default="shadow")
  p.add_argument("--categories", nargs="*", default=[])
  p.add_argument("--parts", nargs="*", default=[])
  p.add_argument("--names", nargs="*", default=[], help="only these bank rows (kettle_0000#2)")
  p.add_argument("--per-group", type=int, default=4, help="rows per (category, part)")
  p.add_argument("--population", type=int, default=32, help="rollouts per iteration")
  p.add_argument("--elites", type=int, default=None,
                 help="best rollouts kept per iteration (default: a fifth of the population)")
  p.add_argument("--iterations", type=int, default=8)
  p.add_argument("--mass-scale", type=float, default=1.0,
                 help="the object's mass and inertia times this")
  p.add_argument("--finger-strength", type=float, default=1.0,
                 help="the finger servos' gain and force limit times this (the "
                      "hand's own: 1)")
  p.add_argument("--max-extent", type=float, default=0.0,
                 help="m: objects larger than this half diagonal scaled down (0: as made)")
  p.add_argument("--lifted", type=float, default=0.05,
                 help="m the object must rise, held, to count as lifted")
  p.add_argument("--seed", type=int, default=0)
  a = p.parse_args(argv)
  if not a.run_dir.is_dir():
    p.error(f"run folder {a.run_dir} does not exist")
  if a.elites is None:
    a.elites = max(1, a.population // 5)
  if a.population < 2 or not 1 <= a.elites < a.population:
    p.error(f"--population {a.population} / --elites {a.elites}: need 1 <= elites < population")
  if a.iterations < 1 or a.mass_scale <= 0 or a.finger_strength <= 0:
    p.error("--iterations must be >= 1, --mass-scale and --finger-strength > 0")
  return a


def rollout_args(a) -> argparse.Namespace:
  """pseudo_pose_lift's arguments for one rollout (its defaults, our run)."""
  return ppl.parse_args([str(a.run_dir), str(a.out_dir), "--hand", a.hand,
                         "--max-extent", str(a.max_extent), "--lifted", str(a.lifted)])


def scale_fingers(m, finger_ctrl: np.ndarray, strength: float) -> None:
  """Multiplies the finger position servos' kp and force limit by `strength`.

  A position actuator's force is kp (ctrl - length): gainprm[0] = kp and
  biasprm[1] = -kp, so both scale; the force range scales with them."""
  m.actuator_gainprm[finger_ctrl, 0] *= strength
  m.actuator_biasprm[finger_ctrl, 1] *= strength
  m.actuator_forcerange[finger_ctrl] *= strength


def perturbed_pose(h: np.ndarray, theta: np.ndarray) -> np.ndarray:
  """The pose (6 + fingers,) with theta's wrist offsets added."""
  out = np.array(h, np.float64)
  out[:6] += theta[:6]
  return out


def score(res: dict) -> float:
  """Higher is better. Held at the end: the object's rise (clipped) plus a
  bonus; not held: at most a 2 cm rise counts, so an object thrown up by an
  unstable contact never outranks one the hand lifts. Below that, fingertips
  on the object after the close (up to 0.01) and their distance to the
  requested part (up to -0.005) rank the samples that move nothing, so the
  search has a direction before its first lift."""
  if not res["finite"]:
    return -1.0
  rise = float(np.clip(res["rise_m"], -0.05, 0.2))
  sad = res.get("sad_closed_cm")
  sad = 50.0 if sad is None or not np.isfinite(sad) else min(sad, 50.0)
  shaping = 0.002 * res.get("touching_closed", 0) - 1e-4 * sad
  return (rise + 0.05 if res["held"] else min(rise, 0.02)) + shaping


def search_row(env, row: int, state, a, ra, rng: np.random.Generator) -> dict:
  """Cross-entropy search of one bank row; stops at the first lift."""
  # the env's own scaling: mass, inertia and what mj_setConst derives from them
  m = env.mj_model_for_row(row, a.mass_scale)
  ppl.apply_options(m, ra.opt)
  scale_fingers(m, np.asarray(env.index.finger_ctrl), a.finger_strength)
  h0 = np.asarray(env.bank.pseudo_h[row], np.float64)
  mean, std = START.copy(), (UPPER - LOWER) / 4

  def evaluate(theta):
    ra.squeeze, ra.preshape = float(theta[6]), float(theta[7])
    return ppl.scripted_lift(env, row, state, ra, h=perturbed_pose(h0, theta), m=m)

  first = evaluate(START)
  best = {"theta": START.tolist(), "score": score(first), "result": first}
  rollouts, found_at = 1, (1 if first["lifted"] else None)
  for it in range(a.iterations):
    if found_at is not None:
      break
    thetas = np.clip(mean + std * rng.standard_normal((a.population, len(START))),
                     LOWER, UPPER)
    scores = []
    for theta in thetas:
      res = evaluate(theta)
      rollouts += 1
      s = score(res)
      scores.append(s)
      # the lift that ends the search is the row's grasp, whatever the shaping
      # terms gave an earlier sample
      if s > best["score"] or res["lifted"]:
        best = {"theta": theta.tolist(), "score": s, "result": res}
      if res["lifted"]:
        found_at = rollouts
        break
    if found_at is None:
      elite = thetas[np.argsort(scores)[::-1][:a.elites]]
      mean, std = elite.mean(0), np.maximum(elite.std(0), 0.02 * (UPPER - LOWER))
  r = best["result"]
  return {"row": row, "found": found_at is not None, "rollouts": rollouts,
          "found_at": found_at, "pseudo_pose_lifted": bool(first["lifted"]),
          "pseudo_pose_rise_m": first["rise_m"], "best_theta": best["theta"],
          "best_rise_m": r["rise_m"], "best_held": r.get("held"),
          "best_sad_cm": r.get("sad_cm"), "best_touching": r.get("touching")}


def summarise(results: list[dict], cats: list[str], parts: list[str]) -> dict:
  groups = collections.defaultdict(list)
  for r in results:
    groups[f"{cats[r['row']]}:{parts[r['row']]}"].append(r)
  return {k: {"rows": len(g), "pseudo_pose_lifted": sum(r["pseudo_pose_lifted"] for r in g),
              "found": sum(r["found"] for r in g),
              "found_on_part": sum(r["found"] and r["best_sad_cm"] is not None
                                   and r["best_sad_cm"] < 4.0 for r in g),
              "median_rollouts_found": (float(np.median([r["found_at"] for r in g if r["found"]]))
                                        if any(r["found"] for r in g) else None),
              "median_best_rise_cm": 100 * float(np.median([r["best_rise_m"] or 0.0 for r in g]))}
          for k, g in sorted(groups.items())}


def markdown(table: dict, a) -> str:
  lines = [f"# Open-loop grasp search near the pseudo poses ({a.run_dir}, MuJoCo C)", "",
           f"Cross-entropy search, {a.iterations} iterations x {a.population} rollouts "
           f"({a.elites} elites), stopping at the first lift (rose >= {a.lifted} m, hand on "
           f"it); wrist offsets within +-{UPPER[0]} m / +-{UPPER[3]} rad of the pseudo pose, "
           f"squeeze 0-3, preshape 0-1; mass x{a.mass_scale}; finger servos x{a.finger_strength}; max_extent "
           f"{a.max_extent or 'as made'}; seed {a.seed}. On part: the first lifting grasp's SAD "
           f"< 4 cm (the search stops at a lift wherever it holds, so a lower bound).",
           "", "| category:part | rows | lifted from the pseudo pose | found | found on part "
           "| median rollouts to find | median best rise (cm) |", "|---|---|---|---|---|---|---|"]
  f = lambda v: "-" if v is None else f"{v:.0f}"
  for k, t in table.items():
    lines.append(f"| {k} | {t['rows']} | {t['pseudo_pose_lifted']} | {t['found']} | "
                 f"{t['found_on_part']} | {f(t['median_rollouts_found'])} | "
                 f"{t['median_best_rise_cm']:.1f} |")
  return "\n".join(lines) + "\n"


def main(argv=None) -> int:
  a = parse_args(argv)
  a.out_dir.mkdir(parents=True, exist_ok=True)
  ra = rollout_args(a)
  env = ppl.load_env(ra)
  names, cats, parts = ppl.row_labels(env, a.run_dir)
  rows, why = ppl.chosen_rows(a, names, cats, parts)
  if why:
    print(f"grasp_search: {why}", file=sys.stderr)
    return 2
  # the arguments a row's result depends on (the same filter as pseudo_pose_lift's)
  settings = ppl.run_settings(a)
  problem = ppl.resume_problem(a.out_dir, settings)
  if problem:
    print(f"grasp_search: {problem}; use another OUT_DIR", file=sys.stderr)
    return 2
  io.write_json(a.out_dir / ppl.SETTINGS_FILE, settings)
  done_file = a.out_dir / "rows.jsonl"
  done = ppl.kept_rows(done_file)
  reset = jax.jit(env.reset_with_object)
  key = jax.random.PRNGKey(0)
  t0 = time.time()
  with done_file.open("a") as log:
    for i, row in enumerate(rows):
      if row in done:
        continue
      # one generator per row, so a resumed run searches a row as a fresh one would
      rng = np.random.default_rng([a.seed, row])
      try:
        res = search_row(env, row, reset(key, row), a, ra, rng)
      except Exception as e:  # one bad row never stops the rest
        print(f"grasp_search: row {names[row]} failed: {e}", file=sys.stderr)
        continue
      res["name"] = names[row]
      done[row] = res
      log.write(json.dumps(res) + "\n")
      log.flush()
      print(f"[{i + 1}/{len(rows)}] {names[row]} ({parts[row]}): "
            f"{'found after ' + str(res['found_at']) if res['found'] else 'not found in ' + str(res['rollouts'])}"
            f" rollouts, best rise {100 * (res['best_rise_m'] or 0):.1f} cm "
            f"({time.time() - t0:.0f} s)", flush=True)
  results = [done[r] for r in rows if r in done]
  table = summarise(results, cats, parts)
  io.write_json(a.out_dir / "grasp_search.json",
                {"settings": settings, "groups": table, "rows": results})
  text = markdown(table, a)
  io.write_text(a.out_dir / "grasp_search.md", text)
  print(text)
  return 0


if __name__ == "__main__":
  sys.exit(main())
