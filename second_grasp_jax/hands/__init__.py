"""Dexterous hand models with a floating wrist: Shadow, Allegro, LEAP.

    from second_grasp_jax import hands
    spec = hands.load("shadow")          # HandSpec (frozen dataclass)
    model = spec.model()                 # mujoco.MjModel of the hand alone
    scene_spec.worldbody.add_frame().attach_body(
        spec.spec().body(spec.root_body), "hand/", "")   # into a scene

Every hand: 6 actuated wrist DoF (3 slides + 3 hinges on `hand_root`) followed by
its finger joints, one position actuator per joint in qpos order, primitive
collision geoms only (contype=1, conaffinity=0: no self-collision), a pad site per
fingertip and a palm site whose frame equals the hand_root frame at zero wrist.
See `second_grasp_jax.hands.model` for the conventions.
"""

from second_grasp_jax.hands.model import (HandSpec, ROOT_BODY, WRIST_JOINTS,
                                          build_hand, load)

HAND_NAMES = ("shadow", "allegro", "leap")

__all__ = ["HandSpec", "HAND_NAMES", "ROOT_BODY", "WRIST_JOINTS", "build_hand",
           "load"]
