"""Can the hand lift an object from its pseudo pose? An open-loop check in MuJoCo C.

For each selected bank row of a run, with no policy:
  1. the env's pseudo-pose start (`randomize.pseudo_pose_reset=1`: the wrist at
     the pose's orientation and xy, open fingers, raised to clear the object;
     object yaw 0, no xy noise), held while the object settles on the table;
  2. descend: the wrist servo targets ramp to the pseudo pose's wrist on the
     settled object (its yaw included); with `--approach M`, through a
     pre-grasp point M back along the palm normal (first across at the start
     height, then down to it), then in along the normal; with `--preshape
     S`, the fingers close a share S of the way to the pose on the way down;
  3. close: the finger servo targets ramp to the pose's joints, `--squeeze`
     further on from the open hand (actuator lengths at those joints, so the
     Shadow Hand's coupled distal joints are driven through their tendons);
  4. lift: the wrist z target rises by `--rise` metres from the pose's height
     (`--rise-from-wrist`: from where the wrist stands, which is above it when
     the object stopped the hand; the row's `stalled_cm`), then holds.
It reports per (category, part) how often the object rose by at least
`--lifted` metres with the hand touching it at the end, and how far the
touching fingertips ended from the requested part (SAD: fingertips whose
bodies touch the object; 4 cm is ISR's threshold). The pseudo poses ignore collisions (ik/README.md), so this is a
lower bound on what a grasp near them can do, not on what the hand can do;
a high rate says the requested part is liftable by this hand at this size.

Usage: .venv/bin/python scripts/pseudo_pose_lift.py RUN_DIR OUT_DIR
          [--categories kettle mug] [--parts handle] [--max-extent 0.15]
          [--per-group 6] [--squeeze 0.6] [--rise 0.15] [--rise-from-wrist]
          [--approach 0.08] [--preshape 0.5] [--opt cone=1 impratio=10]
          [--names mug_0000#1 --trace]   # one row, step by step
Writes OUT_DIR/pseudo_pose_lift.{json,md} (atomically); rows are resumed from
OUT_DIR/rows.jsonl, so an interrupted run continues where it stopped.
"""
from __future__ import annotations

import argparse
import collections
import json
import pathlib
import sys
import time

import jax
import mujoco
import numpy as np

from second_grasp_jax import envs, io, objects
from second_grasp_jax.envs import lift, object_bank, rewards
from second_grasp_jax.ik import init


def parse_args(argv=None):
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("run_dir", type=pathlib.Path)
  p.add_argument("out_dir", type=pathlib.Path)
  p.add_argument("--hand", default="shadow")
  p.add_argument("--pseudo-pose-dir", type=pathlib.Path, default=None,
                 help="pseudo_poses.npz folder (default RUN_DIR/ik/HAND): "
                      "compares IK settings on the same contact maps")
  p.add_argument("--categories", nargs="*", default=[])
  p.add_argument("--parts", nargs="*", default=[])
  p.add_argument("--max-extent", type=float, default=0.0,
                 help="m: objects larger than this half diagonal scaled down (0: as made)")
  p.add_argument("--per-group", type=int, default=6,
                 help="rows per (category, part), first in bank order")
  p.add_argument("--squeeze", type=float, default=0.6,
                 help="finger targets this share past the pose, away from the open "
                      "hand (0-3; clipped to the servo ranges)")
  p.add_argument("--rise", type=float, default=0.15, help="m the wrist target rises")
  p.add_argument("--approach", type=float, default=0.0,
                 help="m: descend to a pre-grasp point this far back along the "
                      "palm normal from the pose (over it at the start height, "
                      "then down to it), then move in along the normal; 0: "
                      "ramp straight from the start to the pose")
  p.add_argument("--preshape", type=float, default=0.0,
                 help="share (0-1) of the way from the open hand to the pose's "
                      "fingers that the finger targets ramp to during the descent "
                      "(0: open until the close phase)")
  p.add_argument("--rise-from-wrist", action="store_true",
                 help="raise the wrist target from where the wrist stands, not from "
                      "the pose's height (a hand the object stopped above the pose "
                      "otherwise spends part of the rise unloading)")
  p.add_argument("--trace", action="store_true",
                 help="print each row's object position, wrist height and the hand "
                      "bodies touching the object every 0.1 s (use with --names)")
  p.add_argument("--opt", nargs="*", default=[], metavar="KEY=VALUE",
                 help="MuJoCo option overrides for the C rollout, e.g. cone=1 "
                      "(elliptic) impratio=10 iterations=20 (the env's own "
                      "physics is unchanged)")
  p.add_argument("--names", nargs="*", default=[],
                 help="only these bank rows, by name (mug_0000#1)")
  p.add_argument("--lifted", type=float, default=0.05,
                 help="m the object must rise to count as lifted")
  p.add_argument("--settle", type=float, default=0.5,
                 help="s the object falls and settles before the hand moves")
  p.add_argument("--seconds", type=float, nargs=3, default=(0.8, 0.6, 1.2),
                 metavar=("DESCEND", "CLOSE", "LIFT"))
  a = p.parse_args(argv)
  if not a.run_dir.is_dir():
    p.error(f"run folder {a.run_dir} does not exist")
  # the targets are clipped to the actuators' ranges, so a large squeeze
  # closes every finger as far as its servo goes
  if not 0 <= a.squeeze <= 3:
    p.error(f"--squeeze {a.squeeze}: must be in [0, 3]")
  if not 0 <= a.preshape <= 1:
    p.error(f"--preshape {a.preshape}: must be in [0, 1]")
  if a.approach < 0:
    p.error(f"--approach {a.approach}: must be >= 0")
  try:
    a.opt = dict(parse_option(kv) for kv in a.opt)
  except ValueError as e:
    p.error(f"--opt: {e}")
  return a


def parse_option(kv: str) -> tuple[str, float]:
  """'cone=1' -> ('cone', 1.0), for a numeric field of mujoco.MjOption."""
  key, sep, value = kv.partition("=")
  probe = mujoco.MjModel.from_xml_string("<mujoco/>").opt
  if not sep or not hasattr(probe, key) or not isinstance(getattr(probe, key), (int, float)):
    raise ValueError(f"{kv!r} is not KEY=VALUE for a numeric MjOption field")
  number = float(value)
  if isinstance(getattr(probe, key), int) and not number.is_integer():
    raise ValueError(f"{kv!r}: MjOption.{key} is an integer field")
  return key, number


def apply_options(m: mujoco.MjModel, options: dict[str, float]) -> None:
  for key, value in options.items():
    setattr(m.opt, key, type(getattr(m.opt, key))(value))


def load_env(a) -> lift.LiftEnv:
  run, hand = a.run_dir, a.hand
  return envs.load(f"{hand.capitalize()}Lift", config_overrides={
      "data.objects_dir": str(run / "objects"), "data.contact_dir": str(run / "contact"),
      "data.pseudo_pose_dir": str(a.pseudo_pose_dir or run / "ik" / hand),
      "data.max_extent": a.max_extent,
      "randomize.pseudo_pose_reset": 1.0, "spawn_xy_noise": 0.0, "spawn_yaw_noise": 0.0})


def select_rows(row_categories: list[str], parts: list[str], categories: list[str],
                wanted_parts: list[str], per_group: int) -> list[int]:
  """Bank rows of the wanted categories and parts, at most per_group each."""
  taken = collections.Counter()
  rows = []
  for r, (cat, part) in enumerate(zip(row_categories, parts)):
    if (categories and cat not in categories) or (wanted_parts and part not in wanted_parts):
      continue
    if taken[(cat, part)] < per_group:
      taken[(cat, part)] += 1
      rows.append(r)
  return rows


def actuator_lengths(m: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
  """(nu,) actuator lengths at `qpos`: a position servo's target that holds it."""
  d = mujoco.MjData(m)
  d.qpos[:] = qpos
  mujoco.mj_kinematics(m, d)
  mujoco.mj_comPos(m, d)
  mujoco.mj_tendon(m, d)
  mujoco.mj_transmission(m, d)
  return d.actuator_length.copy()


def touching_tips(m: mujoco.MjModel, d: mujoco.MjData, tip_bodies: np.ndarray,
                  object_body: int) -> np.ndarray:
  """(F,) bool: the fingertip's body is in contact with the object this step."""
  touch = np.zeros(len(tip_bodies), bool)
  for c in d.contact[:d.ncon]:
    b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
    for f, tb in enumerate(tip_bodies):
      if {b1, b2} == {tb, object_body}:
        touch[f] = True
  return touch


def hand_holds(m: mujoco.MjModel, d: mujoco.MjData, object_body: int) -> bool:
  """Some body other than the world (the table) touches the object this step."""
  for c in d.contact[:d.ncon]:
    b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
    if object_body in (b1, b2) and 0 not in (b1, b2):
      return True
  return False


def trace_line(m: mujoco.MjModel, d: mujoco.MjData, idx, obj_q: int, z_ctrl: int,
               phase: str, t: float) -> str:
  """One `--trace` line: object position, wrist height (target, actual), the
  hand bodies touching the object."""
  obj = d.qpos[obj_q:obj_q + 3]
  bodies = set()
  for c in d.contact[:d.ncon]:
    b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
    if idx.object_body in (b1, b2):
      other = b2 if b1 == idx.object_body else b1
      if other != 0:  # the world body is the table
        bodies.add(m.body(other).name)
  return (f"  {phase:7s} {t:4.1f} s  object ({obj[0]:+.3f}, {obj[1]:+.3f}, {obj[2]:.3f}) m  "
          f"wrist z {d.ctrl[z_ctrl]:.3f} target / {d.qpos[idx.wrist_qpos[2]]:.3f}  "
          f"touching: {', '.join(sorted(bodies)) or '-'}")


def approach_direction(wrist: np.ndarray) -> np.ndarray:
  """(3,) unit palm normal (into the grasp) at wrist joints (6,) `wrist`.

  The hinges give R = Rx(a) Ry(b) Rz(c) and the palm normal is +z at zero
  angles (ik/init.py: the IK puts the grasp frame, z into the object, there)."""
  return np.asarray(init.matrix_from_euler_xyz(np.asarray(wrist[3:6])))[:, 2]


def descent_waypoints(start: np.ndarray, goal: np.ndarray, approach: float) -> list[np.ndarray]:
  """Wrist targets (6,) the descent passes through, start to goal.

  approach 0: [start, goal]. Otherwise a pre-grasp point `approach` m back
  along the palm normal from the goal: across to over it at the start's
  height (never lower than the pre-grasp point), down to it, then in along
  the normal. The orientation turns to the goal's on the first leg."""
  if approach <= 0:
    return [start, goal]
  pre = goal.copy()
  pre[:3] = goal[:3] - approach * approach_direction(goal)
  over = pre.copy()
  over[2] = max(start[2], pre[2])
  return [start, over, pre, goal]


def along_waypoints(points: list[np.ndarray], u: float) -> np.ndarray:
  """The point a share u in [0, 1] of the way along equal-time legs."""
  legs = len(points) - 1
  k = min(int(u * legs), legs - 1)
  t = u * legs - k
  return points[k] + t * (points[k + 1] - points[k])


def pose_penetration(m: mujoco.MjModel, idx, qpos: np.ndarray,
                     wrist: np.ndarray, fingers: np.ndarray
                     ) -> tuple[float, float, list[float]]:
  """(fingertip bodies, other hand bodies, each fingertip body): the deepest
  penetration (m, >= 0) of the hand's collision geoms into the object with the
  hand set at the pose; the list follows `idx.fingertip_sites`.

  `qpos` holds the object where it spawned; `wrist` (6,) is the pose's wrist
  relative to it (world axes), `fingers` the pose's joints. Table contacts are
  left out. The IK places the fingertip pad sites only, so this is what the
  rest of the hand (and the fingertip geoms around the sites) does at the pose.
  """
  d = mujoco.MjData(m)
  d.qpos[:] = qpos
  obj_q = int(m.jnt_qposadr[m.body_jntadr[idx.object_body]])
  d.qpos[idx.wrist_qpos] = wrist + np.r_[qpos[obj_q:obj_q + 3], 0.0, 0.0, 0.0]
  d.qpos[idx.finger_qpos] = fingers
  mujoco.mj_forward(m, d)
  tip_bodies = m.site_bodyid[idx.fingertip_sites].tolist()
  per_tip = dict.fromkeys(tip_bodies, 0.0)
  deepest = {True: 0.0, False: 0.0}
  for c in d.contact[:d.ncon]:
    b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
    if idx.object_body not in (b1, b2):
      continue
    other = b2 if b1 == idx.object_body else b1
    if other != 0:  # the world body is the table
      deepest[other in per_tip] = max(deepest[other in per_tip], -float(c.dist))
      if other in per_tip:
        per_tip[other] = max(per_tip[other], -float(c.dist))
  return deepest[True], deepest[False], [per_tip[b] for b in tip_bodies]


def scripted_lift(env: lift.LiftEnv, row: int, state, a, h: np.ndarray | None = None,
                  m: mujoco.MjModel | None = None) -> dict:
  """One open-loop grasp of bank row `row` from reset state `state` (one world).

  `h` (6 + fingers,): the pose to grasp at, object frame (default: the row's
  pseudo pose; the start above the object stays the row's). `m`: the row's
  model (`env.mj_model_for_row(row)`, options applied), to reuse across calls.
  """
  idx = env.index
  if m is None:
    m = env.mj_model_for_row(row)
    apply_options(m, a.opt)
  d = mujoco.MjData(m)
  d.qpos[:] = np.asarray(state.data.qpos, np.float64)
  d.ctrl[:] = np.asarray(state.data.ctrl, np.float64)
  mujoco.mj_forward(m, d)
  h = np.asarray(env.bank.pseudo_h[row] if h is None else h, np.float64)
  obj_q = int(m.jnt_qposadr[m.body_jntadr[idx.object_body]])
  # the spawned object is not turned (the env's yaw noise is off here)
  at_pose, _ = env._yawed_wrist(h[:6].astype(np.float32), np.float32(0.0))  # pylint: disable=protected-access
  pen_tip, pen_hand, pen_tips = pose_penetration(m, idx, d.qpos.copy(),
                                       np.asarray(at_pose, np.float64), h[6:])
  # the object spawns above the table: let it settle under the raised hand
  for _ in range(max(1, int(round(a.settle / m.opt.timestep)))):
    mujoco.mj_step(m, d)
  obj0 = d.qpos[obj_q:obj_q + 3].copy()
  qw, qx, qy, qz = d.qpos[obj_q + 3:obj_q + 7]
  yaw = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
  wrist, _ = env._yawed_wrist(h[:6].astype(np.float32), np.float32(yaw))  # pylint: disable=protected-access
  wrist_goal = np.asarray(wrist, np.float64) + np.r_[obj0, 0.0, 0.0, 0.0]
  wrist_start = d.ctrl[idx.wrist_ctrl].copy()
  pose = d.qpos.copy()
  pose[idx.finger_qpos] = h[6:]
  closed = actuator_lengths(m, pose)[idx.finger_ctrl]
  open_ = d.ctrl[idx.finger_ctrl].copy()
  lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
  fl, fh = lo[idx.finger_ctrl], hi[idx.finger_ctrl]
  squeezed = np.clip(closed + a.squeeze * (closed - open_), fl, fh)
  dt = m.opt.timestep
  n_desc, n_close, n_lift = (max(1, int(round(s / dt))) for s in a.seconds)
  z_ctrl = idx.wrist_ctrl[2]

  trace_every = max(1, int(round(0.1 / dt)))

  def run(n, update, phase):
    for i in range(n):
      update((i + 1) / n)
      mujoco.mj_step(m, d)
      if not np.all(np.isfinite(d.qpos)):
        return False
      if a.trace and (i + 1) % trace_every == 0:
        print(trace_line(m, d, idx, obj_q, z_ctrl, phase, (i + 1) * dt), flush=True)
    return True

  legs = descent_waypoints(wrist_start, wrist_goal, a.approach)
  preshaped = open_ + a.preshape * (closed - open_)

  def descend(u):
    d.ctrl[idx.wrist_ctrl] = np.clip(along_waypoints(legs, u),
                                     lo[idx.wrist_ctrl], hi[idx.wrist_ctrl])
    d.ctrl[idx.finger_ctrl] = open_ + u * (preshaped - open_)

  def close(u):
    d.ctrl[idx.finger_ctrl] = preshaped + u * (squeezed - preshaped)

  def touch_and_sad():
    # the env's SAD (rewards.success_affordance_distance), touching taken
    # from C's contacts of the fingertips' bodies with the object
    rot = d.xmat[idx.object_body].reshape(3, 3)
    tips_obj = (d.site_xpos[idx.fingertip_sites] - d.xpos[idx.object_body]) @ rot
    region = rewards.region_distance(tips_obj, env.bank.contact_points[row],
                                     env.bank.contact_valid[row])
    touch = touching_tips(m, d, m.site_bodyid[idx.fingertip_sites], idx.object_body)
    return int(touch.sum()), 100 * float(rewards.success_affordance_distance(region, touch))

  not_finite = {"row": row, "finite": False, "lifted": False, "rise_m": None, "sad_cm": None,
                "pen_tip_mm": 1000 * pen_tip, "pen_hand_mm": 1000 * pen_hand,
                "pen_tips_mm": [1000 * p for p in pen_tips]}
  if not (run(n_desc, descend, "descend") and run(n_close, close, "close")):
    return not_finite
  touching_closed, sad_closed = touch_and_sad()
  # The object (palm or phalanges on it) can stop the hand above its pose;
  # rising from the pose's height, such a hand first unloads.
  wrist_z = float(d.qpos[idx.wrist_qpos[2]])
  stalled_cm = 100 * (wrist_z - wrist_goal[2])
  lift_from = wrist_z if a.rise_from_wrist else wrist_goal[2]

  def rise(u):
    d.ctrl[z_ctrl] = min(hi[z_ctrl], lift_from + u * a.rise)

  # moved on the table by the descending and closing hand (knocked away)
  pushed_cm = 100 * float(np.linalg.norm(d.qpos[obj_q:obj_q + 2] - obj0[:2]))
  if not run(n_lift, rise, "lift"):
    return not_finite
  z_end = float(d.qpos[obj_q + 2])
  touching, sad = touch_and_sad()
  # an object thrown up by an unstable contact is not lifted
  held = hand_holds(m, d, idx.object_body)
  return {"row": row, "finite": True, "rise_m": z_end - float(obj0[2]),
          "held": held, "lifted": bool(held and z_end - float(obj0[2]) >= a.lifted),
          "touching_closed": touching_closed, "sad_closed_cm": sad_closed,
          "touching": touching, "sad_cm": sad, "stalled_cm": stalled_cm,
          "pushed_cm": pushed_cm, "pen_tip_mm": 1000 * pen_tip,
          "pen_hand_mm": 1000 * pen_hand, "pen_tips_mm": [1000 * p for p in pen_tips]}


def thumb_opposition(targets: np.ndarray, points: np.ndarray, normals: np.ndarray,
                     valid: np.ndarray, thumb: int = 0) -> float:
  """How squarely the thumb and the other fingers pinch the part, in [-1, 1].

  With d the unit vector from the other fingers' mean IK target to the
  thumb's, n_t the map's outward normal at the thumb's target and n_f the
  mean of the others' (each at the valid point nearest the target): the
  mean of n_t . d and -n_f . d. 1: each side's surface faces away from the
  other, so the two push toward each other through the part (a pinch);
  0: the normals lie across d, and nothing opposes the fingers' push; -1:
  the surfaces face each other (the inside of a loop: pressing spreads).

  Args:
    targets: (F, 3) IK fingertip targets; points, normals: (N, 3); valid: (N,).
  """
  pts, nrm = points[valid], normals[valid]
  near = np.argmin(np.linalg.norm(targets[:, None] - pts[None], axis=-1), axis=1)
  n = nrm[near]
  others = np.delete(np.arange(len(targets)), thumb)
  d = targets[thumb] - targets[others].mean(0)
  d = d / max(np.linalg.norm(d), 1e-9)
  n_f = n[others].mean(0)
  n_f = n_f / max(np.linalg.norm(n_f), 1e-9)
  return float(0.5 * (n[thumb] @ d - n_f @ d))


def opposition_by_map_row(a) -> dict[tuple[int, int], float]:
  """thumb_opposition of every (object_index, intent_index) of the run's maps
  (the IK rows are aligned with the maps; bank rows at other sizes share them)."""
  poses_dir = a.pseudo_pose_dir or a.run_dir / "ik" / a.hand
  poses = np.load(poses_dir / "pseudo_poses.npz")
  fingers = json.loads((poses_dir / "manifest.json").read_text()).get("finger_names", [])
  thumb = fingers.index("thumb") if "thumb" in fingers else 0
  maps = np.load(a.run_dir / "contact" / "contact_maps.npz")
  out = {}
  for r in range(maps["points"].shape[0]):
    if maps["valid"][r].any():
      out[(int(maps["object_index"][r]), int(maps["intent_index"][r]))] = thumb_opposition(
          poses["fingertip_targets"][r], maps["points"][r], maps["normals"][r],
          maps["valid"][r], thumb)
  return out


def _opposed(r: dict) -> bool:
  """The row's pose pinches the part (thumb_opposition > 0.5)."""
  return r.get("opposition") is not None and r["opposition"] > 0.5


def _pushed(r: dict) -> bool:
  return (r.get("pushed_cm") or 0.0) >= 2.0


def _median(results: list[dict], key: str) -> float | None:
  xs = [r[key] for r in results if r.get(key) is not None]
  return float(np.median(xs)) if xs else None


def overall(results: list[dict]) -> dict:
  """The figures over all rows, and the lift rate with and without a pinch."""
  closed = [r["sad_closed_cm"] for r in results if r.get("sad_closed_cm") is not None]
  pinch = [r["lifted"] for r in results if _opposed(r)]
  other = [r["lifted"] for r in results if not _opposed(r)]
  pct = lambda xs: 100.0 * sum(xs) / len(xs) if xs else None
  tips_pen = [p for r in results for p in r.get("pen_tips_mm") or []]
  return {"rows": len(results),
          "lifted_pct": pct([r["lifted"] for r in results]),
          "closed_on_object_pct": pct([r.get("touching_closed", 0) >= 2 for r in results]),
          "median_sad_closed_cm": float(np.median(closed)) if closed else None,
          "thumb_opposed_pct": pct([_opposed(r) for r in results]),
          # the hand stopped 1 cm or more above the pose's height by the object
          "stalled_pct": pct([(r.get("stalled_cm") or 0.0) >= 1.0 for r in results]),
          # moved 2 cm or more across the table before the lift: knocked away
          "pushed_pct": pct([_pushed(r) for r in results]),
          # ended 3 cm or more below where it settled: knocked over or off the table
          "fell_pct": pct([r["finite"] and r["rise_m"] <= -0.03 for r in results]),
          "lifted_pct_pushed": pct([r["lifted"] for r in results if _pushed(r)]),
          "lifted_pct_not_pushed": pct([r["lifted"] for r in results if not _pushed(r)]),
          # hand geoms inside the object at the pose (before any motion)
          "pen_tip_over_5mm_pct": pct([(r.get("pen_tip_mm") or 0.0) > 5.0 for r in results]),
          "pen_hand_over_5mm_pct": pct([(r.get("pen_hand_mm") or 0.0) > 5.0 for r in results]),
          "median_pen_tip_mm": _median(results, "pen_tip_mm"),
          "median_pen_hand_mm": _median(results, "pen_hand_mm"),
          # each fingertip on its own (rows written before this field: none)
          "fingertips_over_5mm_pct": pct([p > 5.0 for r in results
                                          for p in r.get("pen_tips_mm") or []]),
          "median_fingertip_pen_mm": (float(np.median(tips_pen)) if tips_pen else None),
          "lifted_pct_opposed": pct(pinch), "rows_opposed": len(pinch),
          "lifted_pct_not_opposed": pct(other), "rows_not_opposed": len(other)}


def summarise(results: list[dict], row_categories: list[str], parts: list[str]) -> dict:
  groups = collections.defaultdict(list)
  for r in results:
    groups[f"{row_categories[r['row']]}:{parts[r['row']]}"].append(r)
  table = {}
  for key in sorted(groups):
    g = groups[key]
    lifted = [r for r in g if r["lifted"]]
    table[key] = {
        "rows": len(g), "lifted": len(lifted),
        "lifted_pct": 100.0 * len(lifted) / len(g),
        "lifted_on_part_pct": 100.0 * sum(r["sad_cm"] < 4.0 for r in lifted) / len(g),
        "median_sad_cm_lifted": (float(np.median([r["sad_cm"] for r in lifted]))
                                 if lifted else None),
        "thumb_opposed_pct": 100.0 * sum(_opposed(r) for r in g) / len(g),
        # closed on the object: at least two fingertips touch it before the lift
        "closed_on_object_pct": 100.0 * sum(r.get("touching_closed", 0) >= 2
                                            for r in g) / len(g),
        "nonfinite": sum(not r["finite"] for r in g)}
  return table


def markdown(table: dict, total: dict, a) -> str:
  poses = a.pseudo_pose_dir or a.run_dir / "ik" / a.hand
  f = lambda v, fmt=".1f": "-" if v is None else format(v, fmt)
  lines = [f"# Open-loop lifts from the pseudo poses ({poses}, MuJoCo C)", "",
           f"max_extent {a.max_extent or 'as made'}, squeeze {a.squeeze}, "
           f"rise {a.rise} m, lifted = rose >= {a.lifted} m; phases "
           f"{a.seconds[0]}/{a.seconds[1]}/{a.seconds[2]} s; approach "
           f"{a.approach} m back along the palm normal, finger preshape "
           f"{a.preshape} during the descent"
           + (f"; MuJoCo options {a.opt}" if a.opt else "") + ".", "",
           "Thumb opposed: thumb_opposition > 0.5, the pose's thumb and other "
           "fingers on surfaces facing away from each other (a pinch).", "",
           f"All {total['rows']} rows: thumb opposed {f(total['thumb_opposed_pct'])} %, "
           f">= 2 fingertips on the object closed {f(total['closed_on_object_pct'])} % "
           f"(median SAD {f(total['median_sad_closed_cm'], '.2f')} cm), lifted "
           f"{f(total['lifted_pct'])} %: {f(total['lifted_pct_opposed'])} % of the "
           f"{total['rows_opposed']} opposed rows, {f(total['lifted_pct_not_opposed'])} % "
           f"of the other {total['rows_not_opposed']}.", "",
           f"Before the lift the object stopped the descending hand 1 cm or more "
           f"above the pose in {f(total['stalled_pct'])} % of rows, and the hand "
           f"pushed it 2 cm or more across the table in {f(total['pushed_pct'])} % "
           f"(the object ended 3 cm or more below where it settled, knocked "
           f"over or off the table, in {f(total['fell_pct'])} %). Lifted: "
           f"{f(total['lifted_pct_pushed'])} % of the pushed rows, "
           f"{f(total['lifted_pct_not_pushed'])} % of the others; "
           f"the lift starts from "
           f"{'where the wrist stands' if a.rise_from_wrist else 'the pose height'}.", "",
           f"At the pose, before any motion, the fingertip bodies' geoms are "
           f"more than 5 mm inside the object in {f(total['pen_tip_over_5mm_pct'])} % "
           f"of rows (median deepest {f(total['median_pen_tip_mm'])} mm), the other "
           f"hand bodies' in {f(total['pen_hand_over_5mm_pct'])} % (median "
           f"{f(total['median_pen_hand_mm'])} mm); of all fingertips, "
           f"{f(total['fingertips_over_5mm_pct'])} % are more than 5 mm inside "
           f"(median {f(total['median_fingertip_pen_mm'])} mm).", "",
           "| category:part | rows | thumb opposed % | >= 2 fingertips on it, closed % "
           "| lifted % | lifted with SAD < 4 cm % | median SAD of lifts (cm) |",
           "|---|---|---|---|---|---|---|"]
  for key, t in table.items():
    sad = "-" if t["median_sad_cm_lifted"] is None else f"{t['median_sad_cm_lifted']:.1f}"
    lines.append(f"| {key} | {t['rows']} | {t['thumb_opposed_pct']:.0f} | "
                 f"{t['closed_on_object_pct']:.0f} | "
                 f"{t['lifted_pct']:.0f} | {t['lifted_on_part_pct']:.0f} | {sad} |")
  return "\n".join(lines) + "\n"


SETTINGS_FILE = "settings.json"
# Arguments that choose rows or print; a row's result does not depend on them.
_NOT_SETTINGS = ("out_dir", "trace", "names", "categories", "parts", "per_group")


def run_settings(a) -> dict:
  """The arguments a row's result depends on, as JSON gives them back."""
  return json.loads(json.dumps({k: (str(v) if isinstance(v, pathlib.Path) else v)
                                for k, v in vars(a).items() if k not in _NOT_SETTINGS}))


def resume_problem(out_dir: pathlib.Path, settings: dict) -> str | None:
  """Why OUT_DIR's kept rows cannot be resumed under `settings` (None: they can).

  Rows kept under other settings, or by the script before it recorded its
  settings (rows judged without the hand-on-object check, no penetration),
  would be mixed into this run's table."""
  rows = out_dir / "rows.jsonl"
  if not rows.exists() or not rows.read_text().strip():
    return None
  kept_file = out_dir / SETTINGS_FILE
  if not kept_file.exists():
    return f"{rows} was written by an older version of this script (no {SETTINGS_FILE})"
  kept = json.loads(kept_file.read_text())
  changed = sorted(k for k in set(kept) | set(settings) if kept.get(k) != settings.get(k))
  if changed:
    return f"{out_dir} holds rows made with other settings ({', '.join(changed)})"
  return None


def row_labels(env: lift.LiftEnv, run_dir: pathlib.Path
               ) -> tuple[list[str], list[str], list[str]]:
  """(names, categories, parts) of the env's bank rows, from the run's manifest and maps."""
  manifest = objects.load_manifest(run_dir / "objects").objects
  cats = [manifest[int(o)].category for o in np.asarray(env.bank.object_index)]
  parts = [p or "?" for p in object_bank.row_parts(
      run_dir / "contact", env.bank.object_index, env.bank.intent_index)]
  return list(env.row_names), cats, parts


def chosen_rows(a, names: list[str], cats: list[str], parts: list[str]
                ) -> tuple[list[int], str | None]:
  """(rows, why none): the rows `--names` names, else select_rows' by category and part."""
  if a.names:
    unknown = sorted(set(a.names) - set(names))
    if unknown:
      return [], f"no rows named {unknown} in {a.run_dir}"
    return [r for r in range(len(names)) if names[r] in a.names], None
  rows = select_rows(cats, parts, a.categories, a.parts, a.per_group)
  if not rows:
    return [], (f"no rows of categories {a.categories or 'all'} and parts "
                f"{a.parts or 'all'} in {a.run_dir}")
  return rows, None


def kept_rows(done_file: pathlib.Path) -> dict[int, dict]:
  """The rows an interrupted run wrote to `done_file` (rows.jsonl), by bank row."""
  if not done_file.exists():
    return {}
  rows = [json.loads(line) for line in done_file.read_text().splitlines()]
  return {r["row"]: r for r in rows}


def main(argv=None) -> int:
  a = parse_args(argv)
  a.out_dir.mkdir(parents=True, exist_ok=True)
  env = load_env(a)
  names, cats, parts = row_labels(env, a.run_dir)
  rows, why = chosen_rows(a, names, cats, parts)
  if why:
    print(f"pseudo_pose_lift: {why}", file=sys.stderr)
    return 2
  done_file = a.out_dir / "rows.jsonl"
  settings = run_settings(a)
  problem = resume_problem(a.out_dir, settings)
  if problem:
    print(f"pseudo_pose_lift: {problem}; use another OUT_DIR", file=sys.stderr)
    return 2
  io.write_json(a.out_dir / SETTINGS_FILE, settings)
  done = kept_rows(done_file)
  opposition = opposition_by_map_row(a)
  bank_key = lambda r: (int(env.bank.object_index[r]), int(env.bank.intent_index[r]))
  reset = jax.jit(env.reset_with_object)
  key = jax.random.PRNGKey(0)
  t0 = time.time()
  with done_file.open("a") as log:
    for i, row in enumerate(rows):
      if row in done:
        continue
      state = reset(key, row)
      try:
        res = scripted_lift(env, row, state, a)
      except Exception as e:  # one bad row never stops the rest
        print(f"pseudo_pose_lift: row {names[row]} failed: {e}", file=sys.stderr)
        continue
      res["name"] = names[row]
      res["opposition"] = opposition.get(bank_key(row))
      done[row] = res
      log.write(json.dumps(res) + "\n")
      log.flush()
      print(f"[{i + 1}/{len(rows)}] {names[row]} ({parts[row]}): "
            f"rise {res['rise_m'] if res['rise_m'] is None else round(res['rise_m'], 3)} m, "
            f"SAD {res['sad_cm'] if res['sad_cm'] is None else round(res['sad_cm'], 1)} cm "
            f"({time.time() - t0:.0f} s)", flush=True)
  results = [done[r] for r in rows if r in done]
  table, total = summarise(results, cats, parts), overall(results)
  io.write_json(a.out_dir / "pseudo_pose_lift.json",
                {"args": {k: (str(v) if isinstance(v, pathlib.Path) else v)
                          for k, v in vars(a).items()},
                 "overall": total, "groups": table, "rows": results})
  text = markdown(table, total, a)
  io.write_text(a.out_dir / "pseudo_pose_lift.md", text)
  print(text)
  return 0


if __name__ == "__main__":
  sys.exit(main())
