"""MuJoCo's C engine as the lift env's physics (`env.impl="c"`): the reference.

MuJoCo C is the engine both MJX impls re-implement, so rolling a policy out
with `mj_step` doing the physics tells which impl a result can be trusted
under. It found the env's Warp bug of 2026-12-17 (one policy lifted the
unseen kettles in 52 % of episodes under Warp, in 1.3 % under C: every object
box's collision bounds had stayed at 2 cm there; docs/benchmarks/train.md). The observation, reward and success
rule stay the env's jitted code; only the substeps go to C, through
`jax.pure_callback`, one world at a time on the host. It is for evaluation
(hundreds of control steps per second on a CPU), not training.

After C has stepped, `mjx.forward` (jax impl) recomputes the derived fields
the observation reads (body poses, contacts) from the new state. Under MJX,
`mjx.step` leaves them at the substep's start, so the C rollout's observation
is one substep (8 ms) fresher; the dynamics are C's alone.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx
import numpy as np

# mjx.Data fields C reads and writes back: the state and the solver warm start.
STATE_FIELDS = ("qpos", "qvel", "act", "qacc_warmstart", "time")


class CSubsteps:
  """Host callable: `n_substeps` of `mj_step` for a batch of worlds.

  `model_for_row(row, mass_scale)` gives the world's MuJoCo model; models are
  cached per (row, mass_scale), so the env must hold mass_scale fixed.
  """

  def __init__(self, model_for_row: Callable[[int, float], mujoco.MjModel],
               n_substeps: int):
    self._model_for_row = model_for_row
    self._n_substeps = int(n_substeps)
    self._worlds: dict[tuple[int, float], tuple[mujoco.MjModel, mujoco.MjData]] = {}

  def _world(self, row: int, mass_scale: float):
    key = (row, round(mass_scale, 6))
    if key not in self._worlds:
      m = self._model_for_row(row, mass_scale)
      self._worlds[key] = (m, mujoco.MjData(m))
    return self._worlds[key]

  def __call__(self, row, mass_scale, ctrl, qpos, qvel, act, qacc_warmstart, time):
    """Steps each world of a batch whose leading shape `B...` all share (row,
    mass_scale, time: `B...`; ctrl `B... x nu`, qpos `B... x nq`, qvel and
    qacc_warmstart `B... x nv`, act `B... x na`).

    Returns:
      (qpos, qvel, act, qacc_warmstart, time) after the substeps, float32,
      shaped as they came.
    """
    rows = np.asarray(row).reshape(-1)
    scales = np.asarray(mass_scale, np.float64).reshape(-1)
    m, _ = self._world(int(rows[0]), float(scales[0]))  # every world: one scene
    given = dict(ctrl=ctrl, qpos=qpos, qvel=qvel, act=act,
                 qacc_warmstart=qacc_warmstart, time=time)
    width = dict(ctrl=m.nu, qpos=m.nq, qvel=m.nv, act=m.na, qacc_warmstart=m.nv, time=1)
    ins = {k: np.asarray(v, np.float64).reshape(rows.size, width[k])
           for k, v in given.items()}
    outs = {k: np.empty_like(ins[k]) for k in STATE_FIELDS}
    vectors = ("ctrl",) + STATE_FIELDS[:-1]
    for b, (r, s) in enumerate(zip(rows, scales)):
      m, d = self._world(int(r), float(s))
      mujoco.mj_resetData(m, d)
      for k in vectors:
        getattr(d, k)[:] = ins[k][b]
      d.time = ins["time"][b, 0]
      for _ in range(self._n_substeps):
        mujoco.mj_step(m, d)
      for k in STATE_FIELDS[:-1]:
        outs[k][b] = getattr(d, k)
      outs["time"][b, 0] = d.time
    return tuple(outs[k].reshape(np.shape(given[k])).astype(np.float32)
                 for k in STATE_FIELDS)


def step(substeps: CSubsteps, model: mjx.Model, data: mjx.Data, row: jax.Array,
         mass_scale: jax.Array) -> mjx.Data:
  """One control step of one world (vmappable) with C doing the physics.

  Args:
    substeps: the host stepper.
    model: the world's mjx.Model (jax impl), for the forward pass after.
    data: the world's mjx.Data with this step's ctrl set.
    row: () int32 bank row; mass_scale: () its mass factor.
  """
  result_shapes = tuple(jax.ShapeDtypeStruct(getattr(data, k).shape, jnp.float32)
                        for k in STATE_FIELDS)
  new = jax.pure_callback(substeps, result_shapes, row, mass_scale, data.ctrl,
                          *(getattr(data, k) for k in STATE_FIELDS),
                          vmap_method="broadcast_all")
  data = data.replace(**{k: v.astype(getattr(data, k).dtype)
                         for k, v in zip(STATE_FIELDS, new)})
  return mjx.forward(model, data)
