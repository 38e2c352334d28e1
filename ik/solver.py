"""Damped least-squares IK from contact maps to pseudo hand poses (batched, jitted).

For one contact map with finger regions R_f (`assign.py`) and h0 (`init.py`) we
minimise  sum_f min_{y in R_f} || xi_f(h) - y ||^2  (the paper's Eq. ik_objective)
by the appendix's alternating procedure, `iterations` times (12 by default):
  1. y_f* = argmin_{y in R_f} || xi_f(h) - y ||   (nearest target, re-chosen at
     every iteration), e = [xi_f(h) - y_f*]_f  (3F,);
  2. J = d e / d h (3F, nq), fingertip pad Jacobians from MJX kinematics
     (`kinematics.py`, the same columns as MuJoCo's mj_jac);
  3. dh = -W J^T (J W J^T + lambda^2 I)^-1 e, h <- h + eta dh within [lower,
     upper]. W = diag(wrist_weight x6, 1 x n_joints) (W = I: the plain DLS step).
Joint limits (`_limited_step`): a joint the step would push past a limit is set
onto it and frozen (its column of J zeroed), and the other joints are re-solved
for the error that is left, `limit_passes` (1) times; then a final clip, so
limits are never violated. Plain clip-after-step (`limit_passes = 0`) loses the
motion given to a clipped joint and stalls at limit-touching poses.
Damping (`adaptive_damping`, on by default): Levenberg-Marquardt. lambda starts
at `damping`; a step that lowers |e|^2 (targets re-chosen at the new pose) is
kept and lambda *= `damping_down`; one that raises it is undone and lambda *=
`damping_up` (within [`damping_min`, `damping_max`]). The last kept pose's e and
J are carried, so an iteration still costs one linearisation. Off: every step
uses lambda = `damping` and is kept. With the optional keep-out / contact rows
on, both are off (the plain clipped step those terms were tuned with).
Fingers whose region is empty contribute zero rows (zero residual, zero step).

Fingertip standoff (`tip_offset` > 0, off by default): each target is the
chosen point moved `tip_offset` out along its normal, y + d n_y. The pad site
is on the distal geom's surface, but nothing here turns the pad to face the
surface, so the rest of the fingertip geom can lie inside the object; the
offset keeps it further out. `residual` is then measured to the moved targets.

Pad facing (`pad_facing_weight` > 0, off by default): 3 more rows per finger,
w (c_f(h) - (y_f + (depth_f + tip_offset) n_y)), c_f the fingertip's core point
(`kinematics.fingertip_cores`: depth_f straight below the pad site). With the
pad on y_f this turns the pad to face the surface (its normal along n_y), so
the fingertip geom touches the object at y_f instead of lying inside it.

Clearance (`clearance_weight` > 0, off by default; needs the objects'
collision proxies as the distance field, `batched_solver_boxes`): one row per
collision-geom core sphere of the hand (`kinematics.geom_cores`, centre c_k,
radius r_k), w min(phi(c_k) - r_k + slack, 0), phi the signed distance to the
union of the object's proxy boxes. The fingertip rows only place the pad sites,
so without it the palm and the phalanges are free to sink into the object
(on `runs/gpu_split`, 55-62 % of the pseudo poses had a hand body more than
5 mm inside). One-sided: the rows are zero where the hand is clear, and for
an empty map (which keeps h0). `finish_iterations` applies only with the
contact / keep-out rows on (as for pad facing); its finish phase drops
clearance too.

Optional terms beyond the paper's objective, off by default, judged against the
local tangent plane of the nearest contact point y (normal n_y) of a hand point s:
g = (s - y) . n_y, active only within `keepout_radius` of y:
- keep-out (`keepout_weight > 0`): the palm site stays `keepout_margin` outside,
  a row w (g - margin) while g < margin;
- contact (`contact_weight > 0`): K inner-surface samples (palm front, finger
  pads; `kinematics.inner_surface_samples`) are drawn onto the surface, a row
  w g while g < `contact_band` (two-sided: it also pushes them out). This raises
  contact coverage (an enveloping rather than a fingertip-only grasp).
With more rows than joints the same DLS step is taken in joint space,
dh = -(W J^T J + lambda^2 I)^-1 W J^T e (identical by the push-through identity).

Everything has fixed shapes and runs under `jax.jit` + `jax.vmap` over (object,
intent) rows; `lax.scan` carries h through the iterations.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from second_grasp_jax.ik import assign as assign_lib
from second_grasp_jax.ik import init as init_lib
from second_grasp_jax.ik import kinematics as kin_lib


@dataclasses.dataclass(frozen=True)
class SolverParams:
  """Static solver settings (hashable, so they can key a jit cache)."""
  iterations: int = 12
  # lambda (m): caps the step near singularities. 0.05 with wrist_weight 0.5
  # gave the lowest 12-iteration residual of a small sweep on two object sets
  # (docs/benchmarks/ik.md); mink's best lambda there is 0.01-0.02.
  damping: float = 0.05
  step_size: float = 1.0       # eta
  adaptive_damping: bool = True  # Levenberg-Marquardt schedule (`solve`)
  damping_down: float = 0.5    # lambda *= this after a step that lowered the cost
  damping_up: float = 4.0      # lambda *= this after one that raised it (undone)
  damping_min: float = 0.002
  damping_max: float = 0.2
  limit_passes: int = 1        # active-set re-solves for joints hitting limits
  wrist_weight: float = 0.5    # W on the 6 wrist DoF (1 = plain DLS)
  standoff: float = 0.01       # init fingertip clearance (m)
  # Fingertip targets this far out along the contact normal (m). The pad's
  # orientation is free, so with the pad site on the surface the rest of the
  # fingertip geom can be inside the object; 0 = the paper's objective (pads
  # on the contact points).
  tip_offset: float = 0.0
  # Weight of the pad-facing rows (module docstring); 0 = off (the paper).
  pad_facing_weight: float = 0.0
  # Weight of the hand-object clearance rows (module docstring); 0 = off.
  clearance_weight: float = 0.0
  clearance_slack: float = 0.001  # m of penetration the clearance rows allow
  keepout_weight: float = 0.0  # palm keep-out rows; 0 = off
  keepout_margin: float = 0.005
  keepout_radius: float = 0.05
  contact_weight: float = 0.0  # inner-surface contact rows; 0 = off (paper)
  contact_band: float = 0.03   # attract inner samples closer than this (m)
  contact_points: int = 0      # K inner samples (the kinematics table's n_contact)
  min_spread: float = 1e-3
  # Lower bound on the approach normal's z (assign.limit_approach): -1 = any
  # direction (the paper); 0 = never from below the object (a table is there).
  min_approach_z: float = -1.0
  # Two-phase schedule (used only with the surface terms on): the last
  # `finish_iterations` of `iterations` drop the keep-out / contact rows and take
  # the paper's fingertip-only step with the LM schedule at (finish_damping,
  # finish_wrist_weight). The surface phase closes palm and phalanges onto the
  # object; the finish pulls the fingertips back onto their regions (bench,
  # Shadow, 100 objects, 8 + 4: Cov.@5mm 16.4 % at 0.50 mm residual, against
  # 15.4 % at 4.4 mm for 12 surface steps; docs/benchmarks/ik.md).
  finish_iterations: int = 0
  finish_damping: float = 0.05
  finish_wrist_weight: float = 0.5


def _nearest_index(tips, points, masks):
  """(F,) index of each fingertip's nearest point within its region."""
  d2 = jnp.sum((tips[:, None, :] - points[None, :, :]) ** 2, axis=-1)
  return jnp.argmin(jnp.where(masks, d2, jnp.inf), axis=1)


def nearest_targets(tips: jax.Array, points: jax.Array, masks: jax.Array,
                    normals: jax.Array | None = None, offset: float = 0.0
                    ) -> tuple[jax.Array, jax.Array]:
  """Nearest point of each finger's region, optionally lifted off the surface.

  Args:
    tips: (F, 3) fingertip positions.
    points: (N, 3) contact points.
    masks: (F, N) bool regions.
    normals: (N, 3) outward unit normals (needed when offset != 0).
    offset: m along the chosen point's normal (`SolverParams.tip_offset`).

  Returns:
    y: (F, 3) targets (the fingertip itself when the region is empty);
    has: (F,) bool, the region is non-empty.
  """
  idx = _nearest_index(tips, points, masks)
  has = jnp.any(masks, axis=1)
  y = points[idx]
  if offset:
    y = y + offset * normals[idx]
  y = jnp.where(has[:, None], y, tips)
  return y, has


def _surface_rows(p, jac, points, normals, valid, weight, target_gap, upper,
                  radius):
  """Tangent-plane rows: w (g - target_gap) where g = (p - y) . n_y < upper.

  y is the nearest valid contact point of each hand point p (K, 3), n_y its
  normal; rows are active only within `radius` of y (where the tangent plane is a
  fair local model of the surface). Returns rows (K,) and their Jacobian (K, nq).
  """
  d2 = jnp.sum((p[:, None, :] - points[None, :, :]) ** 2, axis=-1)
  d2 = jnp.where(valid[None, :], d2, jnp.inf)
  idx = jnp.argmin(d2, axis=1)
  y, n = points[idx], normals[idx]
  gap = jnp.sum((p - y) * n, axis=-1)
  near = jnp.sqrt(jnp.min(d2, axis=1)) < radius
  active = (gap < upper) & near & jnp.any(valid)
  rows = jnp.where(active, weight * (gap - target_gap), 0.0)
  jrows = jnp.where(active[:, None], weight * jnp.einsum("kc,kcj->kj", n, jac), 0.0)
  return rows, jrows


def sdf_value(sdf: dict, x: jax.Array) -> jax.Array:
  """Trilinear signed distance (positive outside) at (3,) x from a grid.

  sdf: grid (G, G, G) sampled at origin + spacing * (i, j, k); origin (3,);
  spacing (). Points beyond the grid take the boundary value.
  """
  grid = sdf["grid"]
  g = jnp.asarray(grid.shape[:3])
  u = jnp.clip((x - sdf["origin"]) / sdf["spacing"], 0.0, g - 1.0001)
  i0 = jnp.floor(u).astype(jnp.int32)
  t = u - i0
  val = 0.0
  for dx in (0, 1):
    for dy in (0, 1):
      for dz in (0, 1):
        w = ((t[0] if dx else 1 - t[0]) * (t[1] if dy else 1 - t[1])
             * (t[2] if dz else 1 - t[2]))
        val = val + w * grid[i0[0] + dx, i0[1] + dy, i0[2] + dz]
  return val


def field_value(field: dict, x: jax.Array) -> jax.Array:
  """Signed distance (positive outside) at (3,) x from an object's distance field:
  a grid (`sdf_value`: keys grid, origin, spacing) or a union of boxes
  (`rewards.box_sdf`: keys box_center, box_quat, box_half, box_valid). A field
  with no valid box reads 1 m everywhere (no rows)."""
  if "grid" in field:
    return sdf_value(field, x)
  from second_grasp_jax.envs import rewards
  phi = rewards.box_sdf(x[None], field["box_center"], field["box_quat"],
                        field["box_half"], field["box_valid"])[0]
  return jnp.where(jnp.isfinite(phi), phi, 1.0)


def _sdf_rows(p, jac, sdf, weight, target, upper):
  """Object-SDF rows w (phi - target) while phi < upper, Jacobian w grad^T J.

  target and upper: scalars or (K,) per point."""
  phi, grad = jax.vmap(jax.value_and_grad(lambda x: field_value(sdf, x)))(p)
  grad = grad / jnp.maximum(jnp.linalg.norm(grad, axis=-1, keepdims=True), 1e-6)
  active = phi < upper
  rows = jnp.where(active, weight * (phi - target), 0.0)
  jrows = jnp.where(active[:, None], weight * jnp.einsum("kc,kcj->kj", grad, jac),
                    0.0)
  return rows, jrows


def _residual(kin, h, points, normals, masks, offset):
  tips = kin_lib.points(kin, h, kin.tip_slice)
  y, has = nearest_targets(tips, points, masks, normals, offset)
  e = (tips - y) * has[:, None]
  n = jnp.maximum(jnp.sum(has), 1)
  return jnp.sqrt(jnp.sum(e ** 2) / n), y


def _dls(jmat, e, wdiag, lam2):
  """dh = -W J^T (J W J^T + lambda^2 I)^-1 e (row space, the paper's form), or
  the same step in joint space when J has more rows than columns."""
  jw = jmat * wdiag[None, :]
  rows, nq = jmat.shape
  if rows <= nq:
    return -jw.T @ jnp.linalg.solve(jw @ jmat.T + lam2 * jnp.eye(rows), e)
  return -jnp.linalg.solve(jw.T @ jmat + lam2 * jnp.eye(nq), jw.T @ e)


def _limited_step(h, jmat, e, wdiag, lower, upper, lam2, params):
  """h + eta dh with joint limits handled as an active set (fixed passes).

  Plain clip-after-step wastes the motion the DLS step assigns to a joint that
  then gets clipped: the other joints never learn that it did not move, so
  convergence stalls at limit-touching poses. Here a joint the step would push
  past its limit is set onto that limit and frozen (its Jacobian column
  zeroed), and the remaining joints are re-solved for the error left over
  after the frozen joints' (linearised) motion, `limit_passes` times. With
  `limit_passes = 0` this is the plain clipped step.
  """
  free = jnp.ones_like(h)
  fixed_step = jnp.zeros_like(h)      # motion of the frozen joints (to limit)
  step = params.step_size * _dls(jmat, e, wdiag, lam2)
  for _ in range(params.limit_passes):
    over = (free > 0) & ((h + step < lower) | (h + step > upper))
    fixed_step = jnp.where(over, jnp.clip(h + step, lower, upper) - h,
                           fixed_step)
    free = jnp.where(over, 0.0, free)
    e_left = e + jmat @ fixed_step
    step = fixed_step + params.step_size * _dls(jmat * free[None, :], e_left,
                                                wdiag, lam2)
  return jnp.clip(h + step, lower, upper)


def _linearise(kin, h, points, normals, valid, masks, params, sdf=None):
  """Steps 1-2 at h: e (R,), J (R, nq), RMS fingertip residual (), targets (F, 3).

  R = 3F fingertip rows (+ 3F pad-facing rows, + 1 keep-out row, + K contact
  rows, + one clearance row per geom core when enabled).
  """
  f = kin.n_fingers
  use_contact = params.contact_weight > 0
  use_palm = params.keepout_weight > 0
  use_facing = params.pad_facing_weight > 0
  use_clearance = params.clearance_weight > 0
  if use_contact and kin.contact_slice.stop - kin.contact_slice.start == 0:
    raise ValueError("contact_weight > 0 needs a kinematics table with contact "
                     "samples (load_kinematics(hand, n_contact=...))")
  if use_clearance and kin.clearance_slice.stop == kin.clearance_slice.start:
    raise ValueError("clearance_weight > 0 needs a kinematics table with geom "
                     "cores (load_kinematics(hand, clearance=True))")
  if use_clearance and sdf is None:
    raise ValueError("clearance_weight > 0 needs the object's distance field "
                     "(batched_solver_boxes)")
  stop = kin.contact_slice.stop if use_contact else (f + 1 if use_palm else f)
  rows = [np.arange(stop)]
  if use_facing:
    rows.append(np.arange(kin.core_slice.start, kin.core_slice.stop))
  if use_clearance:
    rows.append(np.arange(kin.clearance_slice.start, kin.clearance_slice.stop))
  p, jac = kin_lib.points_and_jacobian(kin, h, np.concatenate(rows))
  n_clear = kin.clearance_slice.stop - kin.clearance_slice.start if use_clearance else 0
  face_stop = p.shape[0] - n_clear
  tips, jtips = p[:f], jac[:f]
  y, has = nearest_targets(tips, points, masks, normals, params.tip_offset)
  e = [((tips - y) * has[:, None]).reshape(-1)]                    # (3F,)
  jrows = [(jtips * has[:, None, None]).reshape(-1, kin.nq)]        # (3F, nq)
  if use_facing:
    # y_f + (depth + offset) n_y = the chosen point moved out by depth more
    ny = normals[_nearest_index(tips, points, masks)]
    core_target = y + jnp.asarray(kin.tip_depth)[:, None] * ny
    w = params.pad_facing_weight * has[:, None]
    e.append((w * (p[stop:face_stop] - core_target)).reshape(-1))
    jrows.append((w[:, :, None] * jac[stop:face_stop]).reshape(-1, kin.nq))
  if use_palm:
    if sdf is None:
      r, jr = _surface_rows(p[f:f + 1], jac[f:f + 1], points, normals, valid,
                            params.keepout_weight, params.keepout_margin,
                            params.keepout_margin, params.keepout_radius)
    else:
      r, jr = _sdf_rows(p[f:f + 1], jac[f:f + 1], sdf, params.keepout_weight,
                        params.keepout_margin, params.keepout_margin)
    e.append(r)
    jrows.append(jr)
  if use_contact:
    if sdf is None:
      r, jr = _surface_rows(p[f + 1:stop], jac[f + 1:stop], points, normals,
                            valid, params.contact_weight, 0.0,
                            params.contact_band, params.keepout_radius)
    else:
      r, jr = _sdf_rows(p[f + 1:stop], jac[f + 1:stop], sdf,
                        params.contact_weight, 0.0, params.contact_band)
    e.append(r)
    jrows.append(jr)
  if use_clearance:
    limit = jnp.asarray(kin.clearance_radius) - params.clearance_slack
    r, jr = _sdf_rows(p[face_stop:], jac[face_stop:], sdf,
                      params.clearance_weight, limit, limit)
    e.append(r)
    jrows.append(jr)
  # an empty map keeps h0 (the fallback's promise): no row of any term, the
  # distance-field ones (keep-out, contact, clearance) included
  any_target = jnp.any(has)
  e = jnp.concatenate(e) * any_target
  jmat = jnp.concatenate(jrows, axis=0) * any_target
  n = jnp.maximum(jnp.sum(has), 1)
  residual = jnp.sqrt(jnp.sum(e[:3 * kin.n_fingers] ** 2) / n)
  return e, jmat, residual, y


def _weights(kin, params):
  return jnp.concatenate([jnp.full(6, params.wrist_weight, jnp.float32),
                          jnp.ones(kin.nq - 6, jnp.float32)])


def dls_step(kin: kin_lib.HandKinematics, h: jax.Array, points: jax.Array,
             normals: jax.Array, valid: jax.Array, masks: jax.Array,
             params: SolverParams, sdf: dict | None = None
             ) -> tuple[jax.Array, jax.Array, jax.Array]:
  """One damped least-squares update at lambda = `params.damping`.

  Args:
    kin: the hand tables.
    h: (nq,) current configuration.
    points, normals: (N, 3) contact map; valid: (N,) bool.
    masks: (F, N) finger regions.
    params: solver settings.
    sdf: optional object distance field (`field_value`: a grid or the proxy
      boxes); when given, the keep-out and contact rows use it instead of the
      map's tangent planes, and the clearance rows (which need it) read it.

  Returns:
    h_new: (nq,) updated, within the joint limits;
    residual: () RMS fingertip-to-region distance at h (before the step);
    targets: (F, 3) the nearest targets used.
  """
  e, jmat, residual, y = _linearise(kin, h, points, normals, valid, masks,
                                    params, sdf)
  h_new = _limited_step(h, jmat, e, _weights(kin, params), kin.lower, kin.upper,
                        params.damping ** 2, params)
  return h_new, residual, y


def solve(kin: kin_lib.HandKinematics, h0: jax.Array, points: jax.Array,
          normals: jax.Array, valid: jax.Array, masks: jax.Array,
          params: SolverParams = SolverParams(), sdf: dict | None = None) -> dict:
  """Runs `params.iterations` DLS steps from h0 for one contact map.

  Returns:
    dict with h (nq,), residual () at the final h, residual_history
    (iterations + 1,) (entry i: at the pose step i starts from, i.e. the last
    kept one with adaptive damping, so non-increasing when the fingertip rows
    are the only rows; with pad facing on the LM judges the total cost, and
    the fingertip RMS can rise; last: final), targets
    (F, 3) (nearest targets at the final h).

  Raises:
    ValueError: when `params.finish_iterations` exceeds `params.iterations`.
  """
  surface_terms = params.contact_weight > 0 or params.keepout_weight > 0
  if params.finish_iterations > params.iterations or params.finish_iterations < 0:
    raise ValueError(f"finish_iterations {params.finish_iterations} must lie in "
                     f"[0, iterations {params.iterations}]")
  if surface_terms and params.finish_iterations > 0:
    return _solve_two_phase(kin, h0, points, normals, valid, masks, params, sdf)
  if surface_terms:
    # The optional surface terms were tuned with the plain clipped step; the LM
    # schedule judges steps by the total cost and rejects the ones that trade
    # fingertip error for contact, which cut their coverage (bench: Shadow
    # Cov.@5mm 15.4 -> 8.2 % for 12+sdf). So they keep the plain step.
    params = dataclasses.replace(params, adaptive_damping=False, limit_passes=0)
  wdiag = _weights(kin, params)
  lin = functools.partial(_linearise, kin, points=points, normals=normals,
                          valid=valid, masks=masks, params=params, sdf=sdf)
  step = lambda h, e, jmat, lam: _limited_step(
      h, jmat, e, wdiag, kin.lower, kin.upper, lam ** 2, params)
  if not params.adaptive_damping:
    def body(h, _):
      e, jmat, res, _ = lin(h)
      return step(h, e, jmat, params.damping), res
    h, hist = jax.lax.scan(body, h0, None, length=params.iterations)
    res, y = _residual(kin, h, points, normals, masks, params.tip_offset)
    return {"h": h, "residual": res,
            "residual_history": jnp.concatenate([hist, res[None]]),
            "targets": y}

  # Levenberg-Marquardt: a step that lowers the cost |e|^2 (targets re-chosen
  # at the new pose) is kept and lambda shrinks; one that raises it is undone
  # (h, e, J of the last kept pose are carried, so no extra kinematics) and
  # lambda grows. One linearisation per iteration, as in the plain loop.
  e0, j0, r0, y0 = lin(h0)
  def lm_body(carry, _):
    h_keep, e_keep, j_keep, r_keep, y_keep, lam = carry
    h_try = step(h_keep, e_keep, j_keep, lam)
    e, jmat, res, y = lin(h_try)
    better = jnp.sum(e ** 2) < jnp.sum(e_keep ** 2)
    pick = lambda a, b: jnp.where(better, a, b)
    lam = pick(jnp.maximum(lam * params.damping_down, params.damping_min),
               jnp.minimum(lam * params.damping_up, params.damping_max))
    carry = (pick(h_try, h_keep), pick(e, e_keep), pick(jmat, j_keep),
             pick(res, r_keep), pick(y, y_keep), lam)
    return carry, r_keep
  carry = (h0, e0, j0, r0, y0, jnp.asarray(params.damping, jnp.float32))
  (h, _, _, res, y, _), hist = jax.lax.scan(lm_body, carry, None,
                                            length=params.iterations)
  return {"h": h, "residual": res,
          "residual_history": jnp.concatenate([hist, res[None]]), "targets": y}


def _solve_two_phase(kin, h0, points, normals, valid, masks, params, sdf):
  """`iterations - finish_iterations` surface steps, then fingertip-only LM steps."""
  n_finish = params.finish_iterations
  surface = dataclasses.replace(params, iterations=params.iterations - n_finish,
                                finish_iterations=0)
  finish = dataclasses.replace(params, iterations=n_finish, finish_iterations=0,
                               contact_weight=0.0, keepout_weight=0.0,
                               pad_facing_weight=0.0, clearance_weight=0.0,
                               damping=params.finish_damping,
                               wrist_weight=params.finish_wrist_weight)
  first = solve(kin, h0, points, normals, valid, masks, surface, sdf)
  out = solve(kin, first["h"], points, normals, valid, masks, finish)
  # one history over all iterations: the surface phase's final entry is the
  # finish phase's first
  out["residual_history"] = jnp.concatenate([first["residual_history"][:-1],
                                             out["residual_history"]])
  return out


def solve_map(kin: kin_lib.HandKinematics, points: jax.Array, normals: jax.Array,
              valid: jax.Array, params: SolverParams = SolverParams(),
              sdf: dict | None = None) -> dict:
  """Contact map -> pseudo pose: assignment, h0, DLS (one row; vmap for batches).

  Args:
    kin: the hand tables.
    points, normals: (N, 3) object frame; valid: (N,) bool.
    params: solver settings.

  Returns:
    dict: h (nq,), h0 (nq,), residual (), residual_history (iterations + 1,),
    targets (F, 3), masks (F, N), status () (assign.OK | EMPTY | SINGLE |
    COLLINEAR). Never NaN: invalid / non-finite points are masked out.
  """
  valid = jnp.asarray(valid, bool) & jnp.all(jnp.isfinite(points), -1) \
      & jnp.all(jnp.isfinite(normals), -1)
  points = jnp.where(valid[:, None], points, 0.0)
  normals = jnp.where(valid[:, None], normals, 0.0)
  a = assign_lib.assign_fingers(points, normals, valid, kin.n_fingers,
                                kin.spec.thumb_index, params.min_spread,
                                params.min_approach_z)
  h0 = init_lib.initial_pose(kin, a, params.standoff)
  out = solve(kin, h0, points, normals, valid, a.masks, params, sdf)
  out.update(h0=h0, masks=a.masks, status=a.status)
  return out


@functools.lru_cache(maxsize=32)
def batched_solver(kin: kin_lib.HandKinematics, params: SolverParams):
  """jit(vmap(solve_map)) over rows: f(points (B, N, 3), normals, valid (B, N))."""
  return jax.jit(jax.vmap(lambda p, n, v: solve_map(kin, p, n, v, params)))


@functools.lru_cache(maxsize=32)
def batched_solver_sdf(kin: kin_lib.HandKinematics, params: SolverParams):
  """Like `batched_solver`, with per-row object SDF grids:
  f(points, normals, valid, grid (B, G, G, G), origin (B, 3), spacing (B,))."""
  def one(p, n, v, grid, origin, spacing):
    return solve_map(kin, p, n, v, params,
                     {"grid": grid, "origin": origin, "spacing": spacing})
  return jax.jit(jax.vmap(one))


@functools.lru_cache(maxsize=32)
def batched_solver_boxes(kin: kin_lib.HandKinematics, params: SolverParams):
  """Like `batched_solver`, with each row's object as a union of proxy boxes (the
  env's collision model; `proxy_surface.load_boxes`): f(points, normals, valid,
  box_center (B, P, 3), box_quat (B, P, 4), box_half (B, P, 3), box_valid (B, P))."""
  def one(p, n, v, center, quat, half, box_valid):
    return solve_map(kin, p, n, v, params,
                     {"box_center": center, "box_quat": quat, "box_half": half,
                      "box_valid": box_valid})
  return jax.jit(jax.vmap(one))
