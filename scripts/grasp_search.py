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

`--start hook` (rows of a `handle` part only) searches around a hook grip of
the handle's outer bar instead of the pseudo pose (`hook_poses`): the palm on
the bar's outside facing the body, turned `--hook-turn` about the vertical,
the knuckle line along the bar, the fingers mid-range so that closing wraps
them through the loop. The four starts (thumb up or down, turned either way)
are tried first and the best is searched around. Its rotation offsets are
applied in the start's palm frame (`turned_pose`): a palm facing the body
square-on (the palm normal along the object's x) is the gimbal lock of the
wrist's X-Y-Z hinges, where offsets added to the angles span only two
rotations, and the turn keeps the starts off it. Use it with `--approach`
(the hand then comes in along the palm normal).

Usage: .venv/bin/python scripts/grasp_search.py RUN_DIR OUT_DIR
          [--categories kettle] [--parts handle] [--per-group 4]
          [--population 32] [--iterations 8] [--mass-scale 1.0]
          [--finger-strength 1.0] [--seed 0] [--start hook --approach 0.08]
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
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import pseudo_pose_lift as ppl  # pylint: disable=wrong-import-position

import handle_clearance  # pylint: disable=wrong-import-position

from second_grasp_jax import io, objects  # pylint: disable=wrong-import-position
from second_grasp_jax.ik import init, kinematics  # pylint: disable=wrong-import-position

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
  p.add_argument("--start", choices=("pseudo", "hook"), default="pseudo",
                 help="search around the pseudo pose, or around a hook grip of the "
                      "handle's outer bar (handle rows only; objects as made)")
  p.add_argument("--approach", type=float, default=0.0,
                 help="pseudo_pose_lift's --approach: m back along the palm normal "
                      "the hand comes in from (0: straight from the start)")
  p.add_argument("--grip-share", type=float, default=0.45,
                 help="--start hook: the bar is put at (g t_x, t_y, t_z) of the palm "
                      "frame, t the mean open fingertip (Shadow: g 0.45 is about 1 cm "
                      "past the knuckles, g 0.37 at them)")
  p.add_argument("--hook-turn", type=float, default=0.35,
                 help="--start hook: rad the palm is turned about the vertical from "
                      "facing the body square-on (0 is the hinges' gimbal lock)")
  a = p.parse_args(argv)
  if not a.run_dir.is_dir():
    p.error(f"run folder {a.run_dir} does not exist")
  if a.elites is None:
    a.elites = max(1, a.population // 5)
  if a.population < 2 or not 1 <= a.elites < a.population:
    p.error(f"--population {a.population} / --elites {a.elites}: need 1 <= elites < population")
  if a.iterations < 1 or a.mass_scale <= 0 or a.finger_strength <= 0:
    p.error("--iterations must be >= 1, --mass-scale and --finger-strength > 0")
  if a.approach < 0:
    p.error(f"--approach {a.approach}: must be >= 0")
  if a.start == "hook" and a.max_extent:
    p.error("--start hook reads the handle from the mesh as made: leave --max-extent at 0")
  return a


def rollout_args(a) -> argparse.Namespace:
  """pseudo_pose_lift's arguments for one rollout (its defaults, our run)."""
  return ppl.parse_args([str(a.run_dir), str(a.out_dir), "--hand", a.hand,
                         "--max-extent", str(a.max_extent), "--lifted", str(a.lifted),
                         "--approach", str(a.approach)])


def settings_of(a) -> dict:
  """pseudo_pose_lift's run settings; the hook options only when used, so a
  folder searched before they existed still resumes."""
  settings = ppl.run_settings(a)
  if a.start == "pseudo":
    settings.pop("start"), settings.pop("grip_share"), settings.pop("hook_turn")
  if a.approach == 0:
    settings.pop("approach")
  return settings


def handle_bar(handle_verts: np.ndarray, body_verts: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
  """The outer bar of a handle loop, object frame.

  outward n: horizontal, from the body's vertex centroid to the handle's; the
  bar is the handle's outermost quarter along n (its vertices), its axis their
  principal direction (turned to +z), its centre their mean and its radius
  how far the outermost vertex stands beyond that centre along n.

  Args:
    handle_verts: (H, 3) the handle part's vertices.
    body_verts: (B, 3) the rest of the object's vertices.

  Returns:
    centre (3,), unit axis (3,), unit outward n (3,), radius (m).
  """
  handle_verts = np.asarray(handle_verts, np.float64)
  out = handle_verts.mean(0) - np.asarray(body_verts, np.float64).mean(0)
  out[2] = 0.0
  # a handle less than a quarter of its own extent off the body's centre
  # (a knife's) has no outward side: n would be noise
  extent = float(np.linalg.norm(np.ptp(handle_verts, axis=0)))
  if np.linalg.norm(out) < 0.25 * extent:
    raise ValueError("the handle is centred over the body: no outward side to hook")
  n = out / np.linalg.norm(out)
  s = handle_verts @ n
  bar = handle_verts[s >= s.max() - 0.25 * (s.max() - s.min())]
  centre = bar.mean(0)
  _, _, vt = np.linalg.svd(bar - centre, full_matrices=False)
  axis = vt[0] if vt[0][2] >= 0 else -vt[0]
  # a straight handle sticking out (a pan's) has its outer end along n: no bar
  # across the palm to hook, and the hook frame would be degenerate
  if abs(axis @ n) > 0.7:
    raise ValueError("the handle's outer end points away from the body: not a loop "
                     "handle with a bar to hook")
  return centre, axis, n, float(s.max() - centre @ n)


def _rot_z(angle: float) -> np.ndarray:
  return Rotation.from_euler("z", angle).as_matrix()


def hook_poses(centre: np.ndarray, axis: np.ndarray, n: np.ndarray, radius: float,
               open_tips: np.ndarray, thumb: int, fingers_mid: np.ndarray,
               grip_share: float, standoff: float = 0.005, turn: float = 0.35
               ) -> list[np.ndarray]:
  """Four hook grips (6 + fingers,) of the bar: knuckle line up and down,
  turned +turn and -turn about the vertical.

  With n_t = Rz(+-turn) n, the palm frame (x finger direction, y knuckle line,
  z palm normal; ik/init.py) is z = -n_t (facing the body), y = +-axis
  squared to z, x = y x z. The palm-frame point (grip_share t_x, t_y, t_z),
  t the mean non-thumb fingertip at the open pose, is put `standoff` m
  outside the bar's outer face along n_t, so closing the fingers wraps them
  round the bar. turn = 0 with n along x is the gimbal lock of the wrist's
  X-Y-Z angles.

  Args:
    centre, axis, n, radius: `handle_bar`'s.
    open_tips: (F, 3) fingertip pads in the palm frame at the open pose.
    thumb: the thumb's row in `open_tips` (left out of t).
    fingers_mid: (J,) the finger joints the grip closes to.
  """
  t = np.delete(np.asarray(open_tips, np.float64), thumb, axis=0).mean(0)
  poses = []
  for sign in (1.0, -1.0):
    for side in (1.0, -1.0):
      n_t = _rot_z(side * turn) @ n
      target = centre + n_t * (radius + standoff)
      z, y = -n_t, sign * axis
      y = y - (y @ z) * z  # square the frame if the bar leans
      y /= np.linalg.norm(y)
      rot = np.stack([np.cross(y, z), y, z], axis=1)
      wrist = target - rot @ np.array([grip_share * t[0], t[1], t[2]])
      angles = np.asarray(init.euler_xyz_from_matrix(rot), np.float64)
      poses.append(np.concatenate([wrist, angles, fingers_mid]))
  return poses


def finger_mid_range(m, finger_qpos: np.ndarray) -> np.ndarray:
  """(J,) the middle of each finger joint's range (the hook's closing target;
  a symmetric abduction joint stays at 0)."""
  joint_of = {int(adr): j for j, adr in enumerate(m.jnt_qposadr)}
  return np.array([m.jnt_range[joint_of[int(q)]].mean() for q in finger_qpos])


def hook_hand(env, hand: str) -> tuple[np.ndarray, int, np.ndarray]:
  """What `hook_poses` needs of the hand, the same for every row: the open
  fingertips in the palm frame (F, 3), the thumb's row and the fingers'
  mid-range (J,)."""
  kin = kinematics.load_kinematics(hand)
  return (init.open_fingertips_palm_frame(kin), kin.spec.thumb_index,
          finger_mid_range(env.mj_model, np.asarray(env.index.finger_qpos)))


def row_hook_poses(env, row: int, run_dir: pathlib.Path, records: list,
                   hand: tuple[np.ndarray, int, np.ndarray], a) -> list[np.ndarray]:
  """`hook_poses` of bank row `row`'s handle (object as made, from its record
  in `records`, the run's manifest objects); `hand`: `hook_hand`'s."""
  if "@x" in env.row_names[row]:  # the mesh as made would not fit a scaled copy
    raise ValueError(f"{env.row_names[row]} is a scaled copy; hook starts need the rows as made")
  rec = records[int(np.asarray(env.bank.object_index)[row])]
  mesh, face_part, names = handle_clearance.object_mesh(run_dir / "objects" / rec.id, rec)
  if "handle" not in names:
    raise ValueError(f"{rec.id} has no part named 'handle'")
  faces = np.asarray(mesh.faces)
  in_handle = np.zeros(len(mesh.vertices), bool)
  in_handle[np.unique(faces[face_part == names.index("handle")])] = True
  verts = np.asarray(mesh.vertices)
  bar = handle_bar(verts[in_handle], verts[~in_handle])
  return hook_poses(*bar, *hand, a.grip_share, turn=a.hook_turn)


def scale_fingers(m, finger_ctrl: np.ndarray, strength: float) -> None:
  """Multiplies the finger position servos' kp and force limit by `strength`.

  A position actuator's force is kp (ctrl - length): gainprm[0] = kp and
  biasprm[1] = -kp, so both scale; the force range scales with them."""
  m.actuator_gainprm[finger_ctrl, 0] *= strength
  m.actuator_biasprm[finger_ctrl, 1] *= strength
  m.actuator_forcerange[finger_ctrl] *= strength


def perturbed_pose(h: np.ndarray, theta: np.ndarray) -> np.ndarray:
  """The pose (6 + fingers,) with theta's wrist offsets added (to the angles:
  the pseudo-pose search's)."""
  out = np.array(h, np.float64)
  out[:6] += theta[:6]
  return out


def turned_pose(h: np.ndarray, theta: np.ndarray) -> np.ndarray:
  """The pose (6 + fingers,) moved by theta[:3] (object frame) and turned by
  the rotation vector theta[3:6] in its own palm frame, R = R0 exp([w]x):
  three rotations at any pose, the hinges' gimbal lock included."""
  out = np.array(h, np.float64)
  r0 = np.asarray(init.matrix_from_euler_xyz(np.asarray(h[3:6])), np.float64)
  turn = Rotation.from_rotvec(np.asarray(theta[3:6], np.float64)).as_matrix()
  out[:3] += theta[:3]
  out[3:6] = np.asarray(init.euler_xyz_from_matrix(r0 @ turn), np.float64)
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


def search_row(env, row: int, state, a, ra, rng: np.random.Generator,
               starts: list[np.ndarray] | None = None, offset=perturbed_pose) -> dict:
  """Cross-entropy search of one bank row; stops at the first lift.

  starts: poses (6 + fingers,) to search around: each is tried at START in
  turn (a lift ends the search there), then the search goes on around the
  best-scoring one; default the row's pseudo pose. offset(h, theta): the
  sampled pose (`perturbed_pose` or `turned_pose`)."""
  # the env's own scaling: mass, inertia and what mj_setConst derives from them
  m = env.mj_model_for_row(row, a.mass_scale)
  ppl.apply_options(m, ra.opt)
  scale_fingers(m, np.asarray(env.index.finger_ctrl), a.finger_strength)
  if starts is None:
    starts = [np.asarray(env.bank.pseudo_h[row], np.float64)]
  mean, std = START.copy(), (UPPER - LOWER) / 4

  def evaluate(theta, h0):
    ra.squeeze, ra.preshape = float(theta[6]), float(theta[7])
    return ppl.scripted_lift(env, row, state, ra, h=offset(h0, theta), m=m)

  firsts = []
  for h in starts:
    firsts.append(evaluate(START, h))
    if firsts[-1]["lifted"]:
      break
  k = (len(firsts) - 1 if firsts[-1]["lifted"]
       else int(np.argmax([score(r) for r in firsts])))
  h0, first = starts[k], firsts[k]
  best = {"theta": START.tolist(), "score": score(first), "result": first}
  rollouts, found_at = len(firsts), (len(firsts) if first["lifted"] else None)
  for it in range(a.iterations):
    if found_at is not None:
      break
    thetas = np.clip(mean + std * rng.standard_normal((a.population, len(START))),
                     LOWER, UPPER)
    scores = []
    for theta in thetas:
      res = evaluate(theta, h0)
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
          # with --start hook, "pseudo_pose_*" is the chosen start's (the
          # table's column says so); the names are kept for older folders
          "found_at": found_at, "pseudo_pose_lifted": bool(first["lifted"]),
          "pseudo_pose_rise_m": first["rise_m"], "start_index": k,
          "start_pose": h0.tolist(), "best_theta": best["theta"],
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
  around = "the pseudo poses" if a.start == "pseudo" else "hook grips of the handles' bars"
  lines = [f"# Open-loop grasp search near {around} ({a.run_dir}, MuJoCo C)", "",
           f"Cross-entropy search, {a.iterations} iterations x {a.population} rollouts "
           f"({a.elites} elites), stopping at the first lift (rose >= {a.lifted} m, hand on "
           f"it); wrist offsets within +-{UPPER[0]} m / +-{UPPER[3]} rad of the start, "
           f"squeeze 0-3, preshape 0-1; mass x{a.mass_scale}; finger servos x{a.finger_strength}; max_extent "
           f"{a.max_extent or 'as made'}; approach {a.approach} m; seed {a.seed}"
           + (f"; hook grip share {a.grip_share}, turned +-{a.hook_turn} rad, rotation "
              f"offsets in the start's palm frame" if a.start == "hook" else "")
           + ". On part: the first lifting grasp's SAD "
           f"< 4 cm (the search stops at a lift wherever it holds, so a lower bound).",
           "", f"| category:part | rows | lifted from the {'pseudo pose' if a.start == 'pseudo' else 'hook start'} | found | found on part "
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
  if a.start == "hook" and not why:
    rows = [r for r in rows if parts[r] == "handle"]
    why = None if rows else "--start hook searches handle rows, and none was chosen"
  if why:
    print(f"grasp_search: {why}", file=sys.stderr)
    return 2
  # the arguments a row's result depends on (the same filter as pseudo_pose_lift's)
  settings = settings_of(a)
  problem = ppl.resume_problem(a.out_dir, settings)
  if problem:
    print(f"grasp_search: {problem}; use another OUT_DIR", file=sys.stderr)
    return 2
  io.write_json(a.out_dir / ppl.SETTINGS_FILE, settings)
  done_file = a.out_dir / "rows.jsonl"
  done = ppl.kept_rows(done_file)
  reset = jax.jit(env.reset_with_object)
  key = jax.random.PRNGKey(0)
  skipped = {}  # name -> why (this run's rows that could not be searched)
  if a.start == "hook":  # the same for every row
    records = objects.load_manifest(a.run_dir / "objects").objects
    hand = hook_hand(env, a.hand)
  t0 = time.time()
  with done_file.open("a") as log:
    for i, row in enumerate(rows):
      if row in done:
        continue
      # one generator per row, so a resumed run searches a row as a fresh one would
      rng = np.random.default_rng([a.seed, row])
      try:
        starts, offset = None, perturbed_pose
        if a.start == "hook":
          starts = row_hook_poses(env, row, a.run_dir, records, hand, a)
          offset = turned_pose
        res = search_row(env, row, reset(key, row), a, ra, rng, starts, offset)
      except Exception as e:  # one bad row never stops the rest
        print(f"grasp_search: row {names[row]} failed: {e}", file=sys.stderr)
        skipped[names[row]] = str(e)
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
                {"settings": settings, "groups": table, "rows": results, "skipped": skipped})
  text = markdown(table, a)
  if skipped:
    text += (f"\n{len(skipped)} rows could not be searched: "
             + "; ".join(f"{k} ({v})" for k, v in sorted(skipped.items())) + "\n")
  io.write_text(a.out_dir / "grasp_search.md", text)
  print(text)
  return 0


if __name__ == "__main__":
  sys.exit(main())
