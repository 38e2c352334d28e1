"""The hand as the environment needs it: an MjSpec with a floating, actuated wrist.

`load_hand(name)` asks `second_grasp_jax.hands.load(name)` (the IK stage's hand
models: 3 world-axis slides + 3 hinges on `hand_root`, primitive collision geoms,
one position actuator per joint) for the hand and reduces it to a `HandInfo`: the
spec to attach into the scene plus the names the env resolves to indices once,
at construction.
"""

from __future__ import annotations

import dataclasses
import importlib
from typing import Any, Sequence

import mujoco

HAND_NAMES = ("shadow", "allegro", "leap")


@dataclasses.dataclass(frozen=True)
class HandInfo:
  """What the scene builder and the env need to know about a hand.

  Attributes:
    name: "shadow" | "allegro" | "leap".
    spec: the hand's MjSpec; its world body holds the hand root. Attached into the
      scene without a prefix, so every name below is valid in the scene.
    wrist_joints: the 6 floating-wrist joints, (slide x, y, z, hinge x, y, z).
    finger_joints: the actuated hand joints (d_theta of them), in the order of
      `theta` in pseudo_poses.npz.
    fingertip_sites: one site per finger (F), thumb included.
    palm_site: a site at the palm centre.
    wrist_body: the body whose frame is the wrist pose (the last body of the
      wrist chain).
    thumb_index: the thumb's index into `fingertip_sites`.
  """

  name: str
  spec: mujoco.MjSpec
  wrist_joints: tuple[str, ...]
  finger_joints: tuple[str, ...]
  fingertip_sites: tuple[str, ...]
  palm_site: str
  wrist_body: str
  thumb_index: int = 0


def _first_attr(obj: Any, names: Sequence[str], default: Any = None) -> Any:
  for n in names:
    if hasattr(obj, n):
      return getattr(obj, n)
  return default


def _from_hand_spec(name: str, hs: Any) -> HandInfo:
  """Adapts a `second_grasp_jax.hands.HandSpec` (IK stage) to a `HandInfo`."""
  spec = _first_attr(hs, ("spec", "mjspec"))
  if callable(spec):
    spec = spec()
  if spec is None:
    xml = _first_attr(hs, ("xml_path", "mjcf_path", "path", "xml"))
    if xml is None:
      raise ValueError(f"hand {name!r}: HandSpec has neither a spec nor an MJCF path")
    xml = str(xml)
    spec = (mujoco.MjSpec.from_string(xml) if xml.lstrip().startswith("<")
            else mujoco.MjSpec.from_file(xml))
  else:
    spec = spec.copy() if hasattr(spec, "copy") else spec
  wrist = tuple(_first_attr(hs, ("wrist_joint_names", "wrist_joints")))
  fingers = tuple(_first_attr(hs, ("finger_joint_names", "hand_joint_names",
                                   "joint_names")))
  fingers = tuple(j for j in fingers if j not in wrist)
  tips = tuple(_first_attr(hs, ("fingertip_site_names", "fingertip_sites",
                                "tip_sites")))
  palm = _first_attr(hs, ("palm_site_name", "palm_site"))
  wrist_body = _first_attr(hs, ("wrist_body_name", "wrist_body", "root_body"))
  if wrist_body is None:  # the body of the last wrist joint
    wrist_body = spec.joint(wrist[-1]).parent.name
  thumb = int(_first_attr(hs, ("thumb_index", "thumb_idx"), 0))
  return HandInfo(name, spec, wrist, fingers, tips, palm, wrist_body, thumb)


def load_hand(name: str) -> HandInfo:
  """Returns the hand named `name` as a `HandInfo`.

  Raises:
    ValueError: naming `name` when it is not a known hand or cannot be loaded.
  """
  if name not in HAND_NAMES:
    raise ValueError(f"env.hand={name!r} is not one of {HAND_NAMES}")
  try:
    hands = importlib.import_module("second_grasp_jax.hands")
  except ModuleNotFoundError:
    hands = None
  if hands is None or not hasattr(hands, "load"):
    raise ValueError(f"env.hand={name!r}: second_grasp_jax.hands.load is missing")
  return _from_hand_spec(name, hands.load(name))
