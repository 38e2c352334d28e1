"""Mug handle loops against the CoACD piece budget (this folder's README).

Usage (from the repository root):
  .venv/bin/python docs/results/cpu-2026-12-18f-handle-loops-kettle-grasps/piece_budget.py \
      runs/gpu_big/objects 8 12 16
Re-makes the collision arrays of each mug of OBJECTS_DIR (regenerated from its
seed) with `collision.max_pieces` = each budget and `split_min_gain` 0.05 (the
gpu preset's), into /tmp, and measures them with scripts/handle_clearance.py
(0.5 mm grid). Budget 8 reproduces the stored proxies.
"""
import pathlib
import sys
import tempfile

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[3] / "scripts"))
import handle_clearance as hc  # pylint: disable=wrong-import-position

from second_grasp_jax import objects  # pylint: disable=wrong-import-position
from second_grasp_jax.config import ConfigDict  # pylint: disable=wrong-import-position
from second_grasp_jax.objects import categories, collision, dataset  # pylint: disable=wrong-import-position

objects_dir, budgets = pathlib.Path(sys.argv[1]), [int(b) for b in sys.argv[2:]]
cfg = dataset.default_config()
mugs = [r for r in objects.load_manifest(objects_dir).objects if r.category == "mug"]
tmp = pathlib.Path(tempfile.mkdtemp())
for budget in budgets:
  got = []
  for rec in mugs:
    lm, _ = categories.generate("mug", int(rec.seed))
    col = ConfigDict({**cfg.collision.to_dict(), "max_pieces": budget, "split_min_gain": 0.05})
    arrays, _ = collision.build_collision(lm.to_trimesh(), np.asarray(lm.face_part), col,
                                          cfg.mass, name=rec.id)
    path = tmp / f"{rec.id}_{budget}.npz"
    np.savez(path, **arrays)
    m = hc.measure(objects_dir / rec.id, rec, path, 0.0005)
    got.append((m["pieces_clearance_mm"], m["proxy_clearance_mm"]))
  g = np.array(got)
  print(f"mug, CoACD max_pieces {budget}: median clearance pieces {np.median(g[:, 0]):.1f} mm, "
        f"boxes {np.median(g[:, 1]):.1f} mm; a 9 mm finger fits: pieces "
        f"{int((g[:, 0] >= 9).sum())}/{len(g)}, boxes {int((g[:, 1] >= 9).sum())}/{len(g)}",
        flush=True)
