"""How wide is each hook lift found by grasp_search --start hook?

For each found row of a search folder: replays the lifting sample exactly, at
x0.5 and x1.5 of the search's mass, and N times with the wrist nudged
(Gaussian, sigma 3 mm on each axis and 0.05 rad about each axis, through the
search's own offsets: `turned_pose` for a hook search; squeeze and preshape
kept). The search's settings are read from its settings.json.
Usage: .venv/bin/python docs/results/cpu-2026-12-24-kettle-hook/robustness.py
          RUN_DIR SEARCH_DIR [N]   -> prints a table, writes SEARCH_DIR/robustness.json
"""
import json
import pathlib
import sys

import jax
import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[3] / "scripts"))
import grasp_search as gs  # noqa: E402
import pseudo_pose_lift as ppl  # noqa: E402

from second_grasp_jax import io  # noqa: E402


def main(run_dir: str, search_dir: str, n: int = 16) -> None:
  search = pathlib.Path(search_dir)
  settings = json.loads((search / "settings.json").read_text())
  rows = [json.loads(line) for line in (search / "rows.jsonl").read_text().splitlines()]
  argv = [run_dir, "/tmp/robustness", "--hand", settings["hand"],
          "--start", settings.get("start", "pseudo"),
          "--approach", str(settings.get("approach", 0.0)),
          "--grip-share", str(settings.get("grip_share", 0.45)),
          "--hook-turn", str(settings.get("hook_turn", 0.35)),
          "--finger-strength", str(settings["finger_strength"]),
          "--mass-scale", str(settings["mass_scale"]),
          "--max-extent", str(settings["max_extent"]), "--lifted", str(settings["lifted"])]
  a = gs.parse_args(argv)
  offset = gs.turned_pose if a.start == "hook" else gs.perturbed_pose
  ra = gs.rollout_args(a)
  env = ppl.load_env(ra)
  reset = jax.jit(env.reset_with_object)
  sigma = np.array([0.003] * 3 + [0.05] * 3 + [0.0, 0.0])
  out = []
  print("| row | exact | x0.5 mass | x1.5 mass | nudged: lifted of N |")
  print("|---|---|---|---|---|")
  for r in rows:
    if not r["found"]:
      continue
    row, theta = r["row"], np.array(r["best_theta"])
    # folders searched before the hook start kept no start: it was the pseudo pose
    h0 = np.array(r.get("start_pose", env.bank.pseudo_h[row]), np.float64)
    state = reset(jax.random.PRNGKey(0), row)
    ra.squeeze, ra.preshape = float(theta[6]), float(theta[7])

    def lifted(th, times=1.0):  # times the search's mass
      m = env.mj_model_for_row(row, a.mass_scale * times)
      ppl.apply_options(m, ra.opt)
      gs.scale_fingers(m, np.asarray(env.index.finger_ctrl), a.finger_strength)
      return bool(ppl.scripted_lift(env, row, state, ra, h=offset(h0, th), m=m)["lifted"])

    rng = np.random.default_rng(row)
    res = {"name": r["name"], "exact": lifted(theta), "mass_x0.5": lifted(theta, 0.5),
           "mass_x1.5": lifted(theta, 1.5),
           "nudged": sum(lifted(theta + sigma * rng.standard_normal(8)) for _ in range(n)), "n": n}
    out.append(res)
    print(f"| {res['name']} | {res['exact']} | {res['mass_x0.5']} | {res['mass_x1.5']} | "
          f"{res['nudged']} of {n} |", flush=True)
  io.write_json(search / "robustness.json", out)


if __name__ == "__main__":
  main(sys.argv[1], sys.argv[2], int(sys.argv[3]) if len(sys.argv) > 3 else 16)
