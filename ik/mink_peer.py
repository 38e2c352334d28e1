"""The peer: the same IK targets solved by mink (MuJoCo C + a QP, CPU, one pose at a time).

For a fair comparison mink gets exactly our inputs: the finger regions (masks) and
the initial pose h0 from `assign.py` / `init.py`, the same number of iterations,
and the same alternating scheme: at every iteration each fingertip's nearest
region point becomes a position-only `mink.FrameTask` target, then one
`mink.solve_ik` step (dt = 1, damping = lambda^2, joint limits as QP constraints
through `mink.ConfigurationLimit`, solver "daqp") is integrated.
Requires `mink==1.3.0` and `daqp==0.11.0` (bench-only; not a package dependency).
"""

from __future__ import annotations

import time

import mujoco
import numpy as np


def solve_row(model: mujoco.MjModel, tip_sites, h0: np.ndarray, points: np.ndarray,
              masks: np.ndarray, iterations: int = 12, damping: float = 0.02,
              solver: str = "daqp") -> tuple[np.ndarray, float]:
  """mink IK for one contact map.

  Args:
    model: the hand model (`HandSpec.model()`).
    tip_sites: (F,) fingertip site names.
    h0: (nq,) initial configuration; points: (N, 3); masks: (F, N) bool.
    iterations, damping, solver: as in our solver (damping is lambda in metres).

  Returns:
    h: (nq,) final configuration; residual: RMS fingertip-to-region distance (m).
  """
  import mink
  cfg = mink.Configuration(model, q=np.asarray(h0, np.float64))
  tasks = [mink.FrameTask(frame_name=s, frame_type="site", position_cost=1.0,
                          orientation_cost=0.0) for s in tip_sites]
  limits = [mink.ConfigurationLimit(model)]
  has = masks.any(axis=1)
  site_ids = [model.site(s).id for s in tip_sites]

  def targets():
    tips = cfg.data.site_xpos[site_ids]
    d2 = np.sum((tips[:, None] - points[None]) ** 2, -1)
    d2 = np.where(masks, d2, np.inf)
    idx = np.argmin(d2, axis=1)
    return tips, points[idx]

  for _ in range(iterations):
    _, y = targets()
    active = []
    for t, yf, ok in zip(tasks, y, has):
      if ok:
        t.set_target(mink.SE3.from_translation(yf.astype(np.float64)))
        active.append(t)
    if not active:
      break
    vel = mink.solve_ik(cfg, active, 1.0, solver, damping=damping ** 2,
                        limits=limits)
    cfg.integrate_inplace(vel, 1.0)
  tips, y = targets()
  e = (tips - y)[has]
  residual = float(np.sqrt(np.sum(e ** 2) / max(len(e), 1))) if len(e) else 0.0
  return cfg.q.copy(), residual


def solve_rows(model, tip_sites, h0, points, masks, iterations=12, damping=0.02):
  """Serial mink over rows; returns (h (M, nq), residual (M,), seconds per pose).

  The first row is solved once untimed: it pays mink's and the QP solver's
  one-off set-up, which is not a per-pose cost.
  """
  hs, rs = [], []
  if len(h0):
    solve_row(model, tip_sites, h0[0], points[0], masks[0], iterations, damping)
  t0 = time.perf_counter()
  for i in range(len(h0)):
    h, r = solve_row(model, tip_sites, h0[i], points[i], masks[i], iterations,
                     damping)
    hs.append(h)
    rs.append(r)
  dt = (time.perf_counter() - t0) / max(len(h0), 1)
  return np.stack(hs), np.asarray(rs), dt
