"""Pseudo poses with the hook grips a grasp search found, for a training run.

`grasp_search.py --start hook` finds, for some handle rows, a hook grip of
the handle's outer bar that lifts the object in MuJoCo C. This writes a copy
of a run's `ik/<hand>/pseudo_poses.npz` in which each such row's pose is that
grip: the search's lifting wrist (the start moved and turned by its offsets,
`grasp_search.turned_pose`) with the start's fingers. Every other row keeps the IK's pose. The env reads the copy through
`data.pseudo_pose_dir`, so a training run can be pointed at it without
re-running a stage:

  --set 'env.overrides=(..., "data.pseudo_pose_dir=OUT_DIR")'

Only rows the search found on the part are replaced (the lifting sample's
fingertips within `--max-sad-cm` of the requested part, 4 cm: ISR's
threshold): a hook start that lifted nothing, or lifted the object by
something else, is no better a target than the IK's pose. The squeeze and preshape the
search used are not part of a pose. `wrist_pos`, `wrist_rot` and `theta`
follow `h`; `h0`, `residual` and `status` stay the IK's; `hook` (M,) bool
marks the replaced rows.

Usage: .venv/bin/python scripts/hook_pseudo_poses.py RUN_DIR SEARCH_DIR... OUT_DIR
          [--hand shadow] [--max-sad-cm 4]
Writes OUT_DIR/pseudo_poses.npz (atomically) and OUT_DIR/hook_pseudo_poses.json
(which rows, from which search); copies the IK's manifest.json beside them.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import shutil
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import grasp_search  # pylint: disable=wrong-import-position

from second_grasp_jax import io, objects  # pylint: disable=wrong-import-position


def parse_args(argv=None):
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("run_dir", type=pathlib.Path)
  p.add_argument("paths", type=pathlib.Path, nargs="+", metavar="SEARCH_DIR... OUT_DIR")
  p.add_argument("--hand", default="shadow")
  p.add_argument("--max-sad-cm", type=float, default=4.0,
                 help="replace a row only if its lift ended with the fingertips this "
                      "close to the requested part")
  a = p.parse_args(argv)
  if len(a.paths) < 2:
    p.error("name at least one SEARCH_DIR and the OUT_DIR")
  a.searches, a.out_dir = a.paths[:-1], a.paths[-1]
  ik = a.run_dir / "ik" / a.hand / "pseudo_poses.npz"
  if not ik.exists():
    p.error(f"{ik} does not exist")
  for s in a.searches:
    if not (s / "rows.jsonl").exists():
      p.error(f"{s} holds no grasp_search rows.jsonl")
  if a.out_dir.resolve() == ik.parent.resolve():
    p.error("OUT_DIR must not be the run's own ik folder")
  return a


def map_row_names(run_dir: pathlib.Path) -> list[str]:
  """The env's row name `<object_id>#<intent>` of each contact-map row."""
  ids = [r.id for r in objects.load_manifest(run_dir / "objects").objects]
  with np.load(run_dir / "contact" / "contact_maps.npz") as z:
    return [f"{ids[int(o)]}#{int(k)}" for o, k in zip(z["object_index"], z["intent_index"])]


def found_grips(search_dirs: list[pathlib.Path], max_sad_cm: float = 4.0
                ) -> dict[str, dict]:
  """name -> {"h": (nq,) grip, "search": folder} for each row a hook search
  found, lifted with the fingertips within `max_sad_cm` of the part.

  A row found by several searches takes the first folder's grip."""
  grips: dict[str, dict] = {}
  for folder in search_dirs:
    settings = json.loads((folder / "settings.json").read_text())
    if settings.get("start") != "hook":
      raise ValueError(f"{folder} is not a --start hook search")
    if "hook_turn" not in settings:  # offsets then went to the angles
      raise ValueError(f"{folder} was searched before the hook's palm-frame offsets; "
                       "search it again")
    for line in (folder / "rows.jsonl").read_text().splitlines():
      r = json.loads(line)
      sad = r.get("best_sad_cm")
      if not r["found"] or sad is None or sad >= max_sad_cm or r["name"] in grips:
        continue
      if "@x" in r["name"]:
        raise ValueError(f"{folder}: row {r['name']} is a scaled copy; search the rows as made")
      h = grasp_search.turned_pose(np.asarray(r["start_pose"], np.float64),
                                   np.asarray(r["best_theta"], np.float64))
      grips[r["name"]] = {"h": h, "search": str(folder)}
  return grips


def replace_poses(poses: dict[str, np.ndarray], names: list[str], grips: dict[str, dict]
                  ) -> tuple[dict[str, np.ndarray], list[str]]:
  """A copy of `poses` (pseudo_poses.npz arrays) with the grips' rows replaced.

  Returns the new arrays and the names of grips with no row in `names`."""
  out = {k: np.array(v) for k, v in poses.items()}
  index = {n: i for i, n in enumerate(names)}
  hook = np.zeros(len(names), bool)
  missing = []
  for name, g in grips.items():
    i = index.get(name)
    if i is None:
      missing.append(name)
      continue
    h = g["h"].astype(out["h"].dtype)
    if h.shape != out["h"][i].shape:
      raise ValueError(f"{name}: the grip has {h.shape[0]} joints, the poses "
                       f"{out['h'].shape[1]} (another hand?)")
    out["h"][i] = h
    out["wrist_pos"][i], out["wrist_rot"][i], out["theta"][i] = h[:3], h[3:6], h[6:]
    hook[i] = True
  out["hook"] = hook
  return out, missing


def main(argv=None) -> int:
  a = parse_args(argv)
  ik_dir = a.run_dir / "ik" / a.hand
  names = map_row_names(a.run_dir)
  poses = dict(np.load(ik_dir / "pseudo_poses.npz"))
  if len(poses["h"]) != len(names):
    print(f"hook_pseudo_poses: {ik_dir}/pseudo_poses.npz has {len(poses['h'])} rows, the "
          f"contact maps {len(names)}", file=sys.stderr)
    return 2
  try:
    grips = found_grips(a.searches, a.max_sad_cm)
    out, missing = replace_poses(poses, names, grips)
  except ValueError as e:
    print(f"hook_pseudo_poses: {e}", file=sys.stderr)
    return 2
  if missing:
    print(f"hook_pseudo_poses: {len(missing)} found rows are not rows of {a.run_dir} "
          f"(another run?): {missing[:5]}", file=sys.stderr)
    return 2
  a.out_dir.mkdir(parents=True, exist_ok=True)
  io.write_npz(a.out_dir / "pseudo_poses.npz", **out)
  if (ik_dir / "manifest.json").exists():
    shutil.copyfile(ik_dir / "manifest.json", a.out_dir / "manifest.json")
  io.write_json(a.out_dir / "hook_pseudo_poses.json", {
      "run_dir": str(a.run_dir), "hand": a.hand,
      "rows": {n: g["search"] for n, g in sorted(grips.items())}})
  print(f"hook_pseudo_poses: {len(grips)} of {len(names)} rows now hook grips "
        f"-> {a.out_dir / 'pseudo_poses.npz'}")
  return 0


if __name__ == "__main__":
  sys.exit(main())
