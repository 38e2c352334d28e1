"""Sizing MuJoCo Warp's per-world buffers: `warp.njmax`, `warp.contacts_per_world`.

With `impl="warp"`, MJX allocates its buffers up front. Constraint rows get
`njmax` per world, and contacts share a pool of `contacts_per_world * max_worlds`.
Rows past the budget are dropped for that step, and MuJoCo Warp prints "nefc
overflow". On an H100 at 16,384 worlds, `njmax=192` overflowed (docs/benchmarks/env.md).

`squeeze_counts` replays a scripted grasp in MuJoCo's C engine (`mj_step`), which
has no such limits, and returns the largest contact and constraint-row counts it
saw. The script lowers the palm onto the object, closes every finger and lifts.
Those counts are what the budget must cover. The tests check the env defaults
against them.
"""

from __future__ import annotations

from typing import Iterable

import mujoco
import numpy as np


def squeeze(m: mujoco.MjModel, env, steps: int = 300) -> tuple[int, int]:
  """(max ncon, max nefc) over a scripted grasp of the object in model `m`.

  The script runs in three phases. For the first 40 % of the steps the wrist z
  target falls 1.5 mm per step. After that every finger target closes by 2 % of
  its range per step. For the last third of the steps the wrist z target also
  rises 2 mm per step.
  """
  idx = env.index
  d = mujoco.MjData(m)
  d.qpos[:] = np.asarray(env._qpos0)  # pylint: disable=protected-access
  d.ctrl[:] = np.asarray(env._ctrl0)  # pylint: disable=protected-access
  cfg = env.config
  adr = int(m.jnt_qposadr[m.body_jntadr[int(idx.object_body)]])
  d.qpos[adr:adr + 3] = [cfg.hand_init.palm_offset[0], cfg.hand_init.palm_offset[1],
                         _table_top() + cfg.spawn_height]
  d.qpos[adr + 3:adr + 7] = [1.0, 0.0, 0.0, 0.0]
  lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
  z = int(np.asarray(idx.wrist_ctrl)[2])
  fingers = np.asarray(idx.finger_ctrl)
  substeps = int(round(cfg.ctrl_dt / cfg.sim_dt))
  max_con = max_efc = 0
  for t in range(steps):
    if t < 0.4 * steps:
      d.ctrl[z] -= 0.0015
    else:
      d.ctrl[fingers] += 0.02 * (hi[fingers] - lo[fingers])
      if t > 2 * steps / 3:
        d.ctrl[z] += 0.002
    np.clip(d.ctrl, lo, hi, out=d.ctrl)
    for _ in range(substeps):
      mujoco.mj_step(m, d)
      max_con, max_efc = max(max_con, d.ncon), max(max_efc, d.nefc)
  return max_con, max_efc


def _table_top() -> float:
  from second_grasp_jax.envs import scene  # pylint: disable=g-import-not-at-top
  return 2 * float(scene.TABLE_HALF[2])


def squeeze_counts(env, rows: Iterable[int], steps: int = 300) -> dict:
  """Largest contact / constraint-row counts of a scripted grasp per bank row.

  Args:
    env: a `LiftEnv` (its C model, bank, initial pose and config are used).
    rows: bank rows to try.
    steps: control steps of the script.

  Returns:
    {"max_ncon": int, "max_nefc": int, "rows": {row: (ncon, nefc)}}.
  """
  per_row = {int(r): squeeze(env.mj_model_for_row(int(r)), env, steps) for r in rows}
  return {"max_ncon": max(c for c, _ in per_row.values()),
          "max_nefc": max(e for _, e in per_row.values()), "rows": per_row}
