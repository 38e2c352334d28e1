"""Procedural everyday objects with semantic parts, at real-world size (metres).

Each category is a function `rng -> (parts, relabel, params)` drawing its
dimensions from seeded ranges; `generate(category, seed)` unions the parts into
one watertight mesh with a part label per face (`shapes.assemble`). The seen /
unseen category split is fixed here, so every run agrees on it.

Frames: z up; the object's natural standing pose (a mug on its base, a hammer
head up); the final mesh is centred on its bounding-box centre.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from second_grasp_jax.objects import shapes as S
from second_grasp_jax.objects.shapes import Relabel

# Part names per category, in label order (face_part indexes this list).
PART_NAMES: dict[str, tuple[str, ...]] = {
    "mug": ("body", "handle", "base"),
    "bottle": ("body", "neck", "cap"),
    "hammer": ("handle", "head"),
    "knife": ("handle", "blade"),
    "pan": ("body", "handle"),
    "spray_bottle": ("body", "nozzle", "trigger"),
    "bowl": ("body", "base"),
    "box": ("body", "lid"),
    "can": ("body", "top", "bottom"),
    "jar": ("body", "lid"),
    "kettle": ("body", "handle", "spout", "lid"),
    "screwdriver": ("handle", "shaft", "tip"),
    "flashlight": ("body", "head", "switch"),
    "wine_glass": ("bowl", "stem", "base"),
    "spatula": ("handle", "blade"),
}

# Fixed split: about 2/3 seen (train + test_seen instances), 1/3 unseen. Each
# unseen category has seen relatives (kettle ~ mug, flashlight ~ can, ...).
SEEN_CATEGORIES = ("mug", "bottle", "hammer", "knife", "pan", "spray_bottle", "bowl",
                   "box", "can", "jar")
UNSEEN_CATEGORIES = ("kettle", "screwdriver", "flashlight", "wine_glass", "spatula")
CATEGORIES = SEEN_CATEGORIES + UNSEEN_CATEGORIES

Parts = list[tuple[str, "S.mf.Manifold"]]


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
  return float(rng.uniform(lo, hi))


def _handle_curve(x0: float, z0: float, x1: float, z1: float, reach: float,
                  n: int = 24) -> np.ndarray:
  """A C-shaped handle centre line in the xz-plane, leaving both ends along +x."""
  return S.bezier([x0, 0, z0], [x0 + 1.35 * reach, 0, z0], [x1 + 1.35 * reach, 0, z1],
                  [x1, 0, z1], n)


def mug(rng):
  h, r = _u(rng, 0.08, 0.12), _u(rng, 0.035, 0.05)
  r_bottom = r * _u(rng, 0.82, 1.0)
  wall, floor = _u(rng, 0.004, 0.007), _u(rng, 0.008, 0.012)
  base_h = 0.7 * floor
  outer = lambda z: r_bottom + (r - r_bottom) * z / h
  body = S.revolve([(0, 0), (r_bottom, 0), (outer(base_h), base_h), (r, h), (r - wall, h),
                    (outer(floor) - wall, floor), (0, floor)])
  z0, z1 = h * _u(rng, 0.18, 0.3), h * _u(rng, 0.72, 0.85)
  reach = _u(rng, 0.025, 0.04)
  grip = _u(rng, 0.004, min(0.007, 0.9 * wall + 0.002))
  path = _handle_curve(outer(z0) - wall / 2, z0, outer(z1) - wall / 2, z1, reach)
  handle = S.tube(path, grip, aspect=_u(rng, 1.0, 1.4))
  params = dict(height=h, radius=r, radius_bottom=r_bottom, wall=wall, floor=floor,
                handle_reach=reach, handle_radius=grip)
  return [("body", body), ("handle", handle)], [Relabel("body", "base", 2, hi=base_h)], params


def bottle(rng):
  rb, hb = _u(rng, 0.028, 0.045), _u(rng, 0.11, 0.19)
  rn, hs, hn = _u(rng, 0.011, 0.016), _u(rng, 0.03, 0.06), _u(rng, 0.02, 0.04)
  rc, hc = rn * _u(rng, 1.1, 1.25), _u(rng, 0.014, 0.024)
  e = 0.15 * rb
  t = np.linspace(0, np.pi / 2, 8)[1:-1]  # shoulder: quarter ellipse to the neck
  shoulder = [(rn + (rb - rn) * np.cos(a), hb + hs * np.sin(a)) for a in t]
  body = S.revolve([(0, 0), (rb - e, 0), (rb, e), (rb, hb)] + shoulder
                   + [(rn, hb + hs), (0, hb + hs)])
  top = hb + hs + hn
  neck = S.cylinder(rn, hb + hs - 0.5 * hs, top)
  cap = S.cylinder(rc, top - 0.6 * hc, top + 0.4 * hc)
  params = dict(body_radius=rb, body_height=hb, neck_radius=rn, shoulder_height=hs,
                neck_height=hn, cap_radius=rc, cap_height=hc)
  return [("body", body), ("neck", neck), ("cap", cap)], [], params


def hammer(rng):
  length, rh = _u(rng, 0.25, 0.33), _u(rng, 0.011, 0.016)
  hl, hw = _u(rng, 0.09, 0.13), _u(rng, 0.022, 0.03)
  zc = length - hw / 2
  handle = S.rounded_box([2 * rh, 1.5 * rh, length - hw / 2], 0.7 * rh,
                         [0, 0, (length - hw / 2) / 2])
  block = S.box([hl * 0.55, hw, hw], [hl * 0.05, 0, zc])
  face_r = hw * _u(rng, 0.55, 0.65)
  face = S.cylinder(face_r, 0, hl * 0.2).rotate([0, 90, 0]).translate([hl * 0.3, 0, zc])
  claw = S.hull([S.box([0.002, hw * 0.9, hw * 0.9], [-hl * 0.22, 0, zc]),
                 S.box([0.002, hw * 0.8, hw * 0.25], [-hl * 0.5, 0, zc - hw * 0.3])])
  params = dict(length=length, handle_radius=rh, head_length=hl, head_width=hw)
  return [("handle", handle), ("head", block), ("head", face), ("head", claw)], [], params


def knife(rng):
  hl, hw, ht = _u(rng, 0.09, 0.13), _u(rng, 0.018, 0.025), _u(rng, 0.012, 0.018)
  bl, bw, bt = _u(rng, 0.1, 0.2), _u(rng, 0.018, 0.035), _u(rng, 0.0018, 0.003)
  handle = S.rounded_box([ht, hw, hl], 0.45 * ht, [0, 0, hl / 2])
  # Outline in (y, z): a narrow tang inside the handle (never flush with its
  # sides), then a straight spine at +y and a curved edge rising to the tip.
  z0, zb, tang = hl - 0.012, hl + 0.004, 0.6 * hw
  tip = np.linspace(0, 1, 8)
  edge = [(bw / 2 - bw * np.sqrt(1 - s ** 2) if s < 1 else bw / 2, zb + bl * (0.6 + 0.4 * s))
          for s in tip]
  outline = ([(tang / 2, z0), (tang / 2, hl + 0.001), (bw / 2, zb), (bw / 2, zb + bl)]
             + edge[::-1][1:] + [(-bw / 2, zb), (-tang / 2, hl + 0.001), (-tang / 2, z0)])
  blade = S.extrude(outline, bt, axis="x")
  params = dict(handle_length=hl, handle_width=hw, blade_length=bl, blade_width=bw,
                blade_thickness=bt)
  return [("handle", handle), ("blade", blade)], [], params


def pan(rng):
  r, depth = _u(rng, 0.07, 0.11), _u(rng, 0.03, 0.055)
  wall = _u(rng, 0.003, 0.005)
  body = S.revolve([(0, 0), (r - 0.01, 0), (r, 0.01), (r, depth), (r - wall, depth),
                    (r - wall, 0.01 + wall * 0.5), (r - 0.01, wall), (0, wall)])
  hl, hr = _u(rng, 0.12, 0.18), _u(rng, 0.0055, 0.0075)
  za = min(depth * 0.6, depth - hr - 0.002)
  za = max(za, 0.01 + hr + 0.001)
  rise = hl * np.tan(np.radians(_u(rng, 5, 15)))
  path = S.bezier([r - wall / 2, 0, za], [r + 0.3 * hl, 0, za], [r + 0.6 * hl, 0, za + rise],
                  [r + hl, 0, za + rise], 20)
  handle = S.tube(path, hr, aspect=_u(rng, 1.5, 1.9))  # flat: wider than tall
  params = dict(radius=r, depth=depth, wall=wall, handle_length=hl, handle_radius=hr)
  return [("body", body), ("handle", handle)], [], params


def spray_bottle(rng):
  rb, hb = _u(rng, 0.03, 0.04), _u(rng, 0.12, 0.17)
  rn, hn = _u(rng, 0.012, 0.015), _u(rng, 0.03, 0.045)
  e = 0.2 * rb
  body = S.revolve([(0, 0), (rb - e, 0), (rb, e), (rb, hb - e), (rb - e, hb), (rn, hb + 0.01),
                    (rn, hb + hn), (0, hb + hn)])
  top = hb + hn
  head_l, head_w, head_h = _u(rng, 0.05, 0.07), _u(rng, 0.022, 0.03), _u(rng, 0.025, 0.035)
  head_l = max(head_l, 2.3 * rn + 0.04)  # the head must reach over the trigger
  head = S.rounded_box([head_l, head_w, head_h], 0.006,
                       [head_l / 2 - rn * 1.3, 0, top + head_h / 2 - 0.004])
  tip = S.cylinder(0.005, 0, 0.012).rotate([0, 90, 0]).translate(
      [head_l - rn * 1.3 - 0.002, 0, top + head_h * 0.6])
  x0 = rn + 0.008
  tz = top + 0.004
  tl = _u(rng, 0.025, 0.035)
  trigger_outline = [(x0, tz), (x0 + 0.012, tz), (x0 + 0.02, tz - tl * 0.5),
                     (x0 + 0.016, tz - tl), (x0 + 0.008, tz - tl), (x0 + 0.008, tz - tl * 0.4)]
  trigger = S.extrude(trigger_outline, _u(rng, 0.01, 0.014), axis="y")
  params = dict(body_radius=rb, body_height=hb, neck_radius=rn, head_length=head_l,
                trigger_length=tl)
  return [("body", body), ("nozzle", head), ("nozzle", tip), ("trigger", trigger)], [], params


def bowl(rng):
  r, h = _u(rng, 0.06, 0.09), _u(rng, 0.045, 0.075)
  wall, rf, fh = _u(rng, 0.004, 0.006), r * _u(rng, 0.4, 0.55), _u(rng, 0.005, 0.008)
  floor = fh + _u(rng, 0.004, 0.007)
  a = np.linspace(0, np.pi / 2, 10)[1:]
  outer = [(rf + (r - rf) * np.sin(t), fh + (h - fh) * (1 - np.cos(t))) for t in a]
  ri = r - wall
  inner = [(ri * np.sin(t), floor + (h - floor) * (1 - np.cos(t))) for t in a[::-1]]
  body = S.revolve([(0, 0), (rf, 0), (rf, fh)] + outer + inner + [(0, floor)])
  params = dict(radius=r, height=h, wall=wall, foot_radius=rf, foot_height=fh)
  return [("body", body)], [Relabel("body", "base", 2, hi=fh)], params


def box(rng):
  sx, sy, sz = _u(rng, 0.05, 0.12), _u(rng, 0.04, 0.1), _u(rng, 0.03, 0.1)
  lid_h, lip = _u(rng, 0.008, 0.016), _u(rng, 0.0015, 0.003)
  body = S.box([sx, sy, sz], [0, 0, sz / 2])
  lid = S.box([sx + 2 * lip, sy + 2 * lip, lid_h], [0, 0, sz - lid_h / 2 + 0.002])
  params = dict(size=[sx, sy, sz], lid_height=lid_h, lid_lip=lip)
  return [("body", body), ("lid", lid)], [], params


def can(rng):
  r, h = _u(rng, 0.026, 0.034), _u(rng, 0.09, 0.13)
  rim, c = _u(rng, 0.006, 0.01), _u(rng, 0.002, 0.004)
  body = S.revolve([(0, 0.002), (r - c, 0), (r, c), (r, rim), (r, h - rim), (r, h - c),
                    (r - c, h), (0, h - 0.002)])
  params = dict(radius=r, height=h, rim=rim)
  return [("body", body)], [Relabel("body", "top", 2, lo=h - rim),
                            Relabel("body", "bottom", 2, hi=rim)], params


def jar(rng):
  r, h = _u(rng, 0.035, 0.05), _u(rng, 0.07, 0.12)
  rn, lid_h = r * _u(rng, 0.75, 0.92), _u(rng, 0.015, 0.025)
  e = 0.2 * r
  body = S.revolve([(0, 0), (r - e, 0), (r, e), (r, h - e), (rn, h), (rn, h + 0.005),
                    (0, h + 0.005)])
  lid = S.cylinder(rn + 0.003, h - 0.002, h - 0.002 + lid_h)
  params = dict(radius=r, height=h, neck_radius=rn, lid_height=lid_h)
  return [("body", body), ("lid", lid)], [], params


def kettle(rng):
  r, h = _u(rng, 0.065, 0.085), _u(rng, 0.13, 0.18)
  rt = r * _u(rng, 0.5, 0.65)
  radius = lambda s: (0.9 * r + 0.1 * r * np.sin(np.pi * s) if s <= 0.5
                      else rt + (r - rt) * np.cos(np.pi * (s - 0.5)))
  side = [(radius(s), s * h) for s in np.linspace(0, 1, 13)[1:-1]]
  body = S.revolve([(0, 0), (r * 0.9, 0)] + side + [(rt, h), (0, h)])
  lid = S.revolve([(0, h - 0.004), (rt * 0.9, h - 0.004), (rt * 0.8, h + 0.01), (0.012, h + 0.012),
                   (0.01, h + 0.025), (0, h + 0.027)])
  clearance = _u(rng, 0.03, 0.045)  # room for fingers between handle and body
  hr = _u(rng, 0.007, 0.01)
  z0, z1 = h * 0.3, h * 0.9
  reach = (r * 1.2 + hr + clearance - 0.5 * (r * 0.8 + rt * 0.95)) / 1.0
  handle = S.tube(_handle_curve(r * 0.8, z0, rt * 0.95, z1, reach), hr, aspect=1.3)
  sl = _u(rng, 0.07, 0.1)
  spout_path = S.bezier([-r * 0.6, 0, h * 0.25], [-r - sl * 0.3, 0, h * 0.3],
                        [-r - sl * 0.6, 0, h * 0.6], [-r - sl * 0.8, 0, h * 0.85], 16)
  spout = S.tube(spout_path, np.linspace(0.014, 0.006, 16))
  params = dict(radius=r, height=h, top_radius=rt, handle_reach=reach, spout_length=sl)
  return ([("body", body), ("handle", handle), ("spout", spout), ("lid", lid)], [], params)


def screwdriver(rng):
  hl, hr = _u(rng, 0.08, 0.11), _u(rng, 0.012, 0.018)
  sl, sr = _u(rng, 0.07, 0.14), _u(rng, 0.0025, 0.004)
  z = np.linspace(0, hl, 9)
  bulge = hr * (0.8 + 0.2 * np.sin(np.pi * z / hl))
  handle = S.revolve([(0, 0)] + [(float(b), float(zz)) for b, zz in zip(bulge, z)]
                     + [(hr * 0.5, hl + 0.008), (0, hl + 0.008)])
  shaft = S.cylinder(sr, hl, hl + sl, segments=16)
  tl = _u(rng, 0.008, 0.014)
  tip = S.hull([S.cylinder(sr, hl + sl - 0.001, hl + sl, segments=16),
                S.box([2.2 * sr, 0.0008, 0.0008], [0, 0, hl + sl + tl])])
  params = dict(handle_length=hl, handle_radius=hr, shaft_length=sl, shaft_radius=sr, tip_length=tl)
  return [("handle", handle), ("shaft", shaft), ("tip", tip)], [], params


def flashlight(rng):
  r, length = _u(rng, 0.012, 0.02), _u(rng, 0.1, 0.16)
  rh, hlen = r * _u(rng, 1.3, 1.7), _u(rng, 0.03, 0.05)
  body = S.revolve([(0, 0), (r * 0.9, 0), (r, 0.003), (r, length), (0, length)])
  head = S.revolve([(0, length - 0.005), (r, length - 0.005), (rh, length + hlen * 0.6),
                    (rh, length + hlen), (0, length + hlen)])
  sw = S.rounded_box([0.006, 0.009, 0.016], 0.0025, [r, 0, length * _u(rng, 0.6, 0.8)])
  params = dict(radius=r, length=length, head_radius=rh, head_length=hlen)
  return [("body", body), ("head", head), ("switch", sw)], [], params


def wine_glass(rng):
  rb, bt = _u(rng, 0.03, 0.04), _u(rng, 0.003, 0.005)
  sh, sr = _u(rng, 0.06, 0.09), _u(rng, 0.003, 0.005)
  bh, wall = _u(rng, 0.07, 0.1), 0.003
  base = S.cylinder(rb, 0, bt)
  stem = S.cylinder(sr, bt * 0.5, bt + sh + 0.002, segments=16)
  r = _u(rng, 0.033, 0.045)
  a = np.linspace(0, np.pi / 2, 10)[1:]
  z0 = bt + sh
  outer = [(r * np.sin(t), z0 + bh * 0.6 * (1 - np.cos(t))) for t in a]
  outer += [(r * (1 - 0.12 * s), z0 + bh * (0.6 + 0.4 * s)) for s in (0.5, 1.0)]
  ri = r - wall
  inner = [(ri * (1 - 0.12 * s), z0 + wall + (bh - wall) * (0.6 + 0.4 * s)) for s in (1.0, 0.5)]
  inner += [(ri * np.sin(t), z0 + wall + (bh - wall) * 0.6 * (1 - np.cos(t))) for t in a[::-1]]
  bowl_ = S.revolve([(0, z0)] + outer + inner[:-1] + [(0, z0 + wall * 1.5)])
  params = dict(base_radius=rb, stem_height=sh, stem_radius=sr, bowl_radius=r, bowl_height=bh)
  return [("bowl", bowl_), ("stem", stem), ("base", base)], [], params


def spatula(rng):
  hl, hw, ht = _u(rng, 0.13, 0.18), _u(rng, 0.016, 0.024), _u(rng, 0.01, 0.015)
  bl, bw, bt = _u(rng, 0.07, 0.1), _u(rng, 0.05, 0.08), _u(rng, 0.002, 0.003)
  handle = S.rounded_box([ht, hw, hl], 0.45 * ht, [0, 0, hl / 2])
  z0 = hl - 0.012
  outline = [(-hw * 0.35, z0), (hw * 0.35, z0), (bw / 2, z0 + bl * 0.35), (bw / 2, z0 + bl),
             (-bw / 2, z0 + bl), (-bw / 2, z0 + bl * 0.35)]
  blade = S.extrude(outline, bt, axis="x")
  params = dict(handle_length=hl, blade_length=bl, blade_width=bw, blade_thickness=bt)
  return [("handle", handle), ("blade", blade)], [], params


GENERATORS: dict[str, Callable] = {
    "mug": mug, "bottle": bottle, "hammer": hammer, "knife": knife, "pan": pan,
    "spray_bottle": spray_bottle, "bowl": bowl, "box": box, "can": can, "jar": jar,
    "kettle": kettle, "screwdriver": screwdriver, "flashlight": flashlight,
    "wine_glass": wine_glass, "spatula": spatula,
}
assert set(GENERATORS) == set(PART_NAMES) == set(CATEGORIES)


def generate(category: str, seed: int) -> tuple[S.LabelledMesh, dict]:
  """Makes one watertight, part-labelled instance of `category`.

  Args:
    category: one of `CATEGORIES`.
    seed: the instance seed (the same seed gives the same mesh, bit for bit).

  Returns:
    (mesh, params): the labelled mesh (centred, metres) and the drawn dimensions.

  Raises:
    ValueError: for an unknown category.
  """
  if category not in GENERATORS:
    raise ValueError(f"unknown category {category!r}; known: {list(CATEGORIES)}")
  rng = np.random.default_rng(seed)
  parts, relabel, params = GENERATORS[category](rng)
  mesh = S.assemble(parts, PART_NAMES[category], relabel)
  return mesh, {k: (np.round(v, 6).tolist() if not isinstance(v, str) else v)
                for k, v in params.items()}


def split_of(category: str, instance: int, n_per_category: int, test_fraction: float) -> str:
  """The split of instance `instance` of `category`: the last instances of a seen
  category are its held-out `test_seen` set."""
  if category in UNSEEN_CATEGORIES:
    return "test_unseen"
  n_test = max(1, int(round(test_fraction * n_per_category))) if n_per_category > 1 else 0
  return "test_seen" if instance >= n_per_category - n_test else "train"
