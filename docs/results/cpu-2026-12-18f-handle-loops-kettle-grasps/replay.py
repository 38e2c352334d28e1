"""Replays the lifting grasps a grasp_search run found, at other masses and
finger strengths (the table in this folder's README).

Usage (from the repository root):
  .venv/bin/python docs/results/cpu-2026-12-18f-handle-loops-kettle-grasps/replay.py \
      RUN_DIR SEARCH_OUT_DIR [--masses 0.25 0.5 0.75 1.0] [--fingers 2 4]
Each found row's best theta is rolled out once per condition (the rollouts
are deterministic); prints one line per row and writes replay.json beside
the search's grasp_search.json.
"""
import argparse
import json
import pathlib
import sys

import jax
import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[3] / "scripts"))
import grasp_search as gs  # pylint: disable=wrong-import-position
import pseudo_pose_lift as ppl  # pylint: disable=wrong-import-position

from second_grasp_jax import io  # pylint: disable=wrong-import-position


def main() -> int:
  p = argparse.ArgumentParser()
  p.add_argument("run_dir", type=pathlib.Path)
  p.add_argument("search_dir", type=pathlib.Path)
  p.add_argument("--masses", type=float, nargs="*", default=[0.25, 0.5, 0.75, 1.0])
  p.add_argument("--fingers", type=float, nargs="*", default=[2.0, 4.0])
  a = p.parse_args()
  settings = json.loads((a.search_dir / "settings.json").read_text())
  ra = gs.rollout_args(gs.parse_args([str(a.run_dir), str(a.search_dir),
                                      "--lifted", str(settings["lifted"]),
                                      "--max-extent", str(settings["max_extent"])]))
  env = ppl.load_env(ra)
  names = list(env.row_names)
  reset = jax.jit(env.reset_with_object)
  obj = env.index.object_body
  fingers = np.asarray(env.index.finger_ctrl)

  def lifted(row, theta, mass, strength):
    m = env.mj_model_for_row(row, mass)  # what mj_setConst derives scales too
    gs.scale_fingers(m, fingers, strength)
    ra.squeeze, ra.preshape = float(theta[6]), float(theta[7])
    h = gs.perturbed_pose(np.asarray(env.bank.pseudo_h[row], np.float64), np.asarray(theta))
    return bool(ppl.scripted_lift(env, row, reset(jax.random.PRNGKey(0), row), ra, h=h,
                                  m=m)["lifted"])

  out = []
  for r in json.loads((a.search_dir / "grasp_search.json").read_text())["rows"]:
    if not r["found"]:
      continue
    res = {"name": names[r["row"]],
           "kg": float(env.mj_model_for_row(r["row"]).body_mass[obj]),
           "mass": {m: lifted(r["row"], r["best_theta"], m, 1.0) for m in a.masses},
           "fingers_at_full_mass": {f: lifted(r["row"], r["best_theta"], 1.0, f)
                                    for f in a.fingers}}
    out.append(res)
    print(res, flush=True)
  io.write_json(a.search_dir / "replay.json", {"rows": out})
  return 0


if __name__ == "__main__":
  sys.exit(main())
