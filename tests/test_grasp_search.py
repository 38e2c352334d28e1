"""scripts/grasp_search.py: the search space, the score, the finger servos, the table."""
import importlib.util
import pathlib
import types

import mujoco
import numpy as np
import pytest

_PATH = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "grasp_search.py"
_spec = importlib.util.spec_from_file_location("grasp_search", _PATH)
gs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(gs)


def test_the_offsets_move_only_the_wrist():
  h = np.arange(12, dtype=float)
  theta = np.array([0.01, -0.02, 0.03, 0.1, -0.2, 0.3, 1.5, 0.5])
  out = gs.perturbed_pose(h, theta)
  np.testing.assert_allclose(out[:6], h[:6] + theta[:6])
  np.testing.assert_array_equal(out[6:], h[6:])
  np.testing.assert_array_equal(h, np.arange(12))  # the row's pose is not changed
  assert np.all(gs.LOWER <= gs.START) and np.all(gs.START <= gs.UPPER)


def test_the_score_ranks_held_rises_first_and_a_blow_up_last():
  held = {"finite": True, "rise_m": 0.06, "held": True}
  thrown = {"finite": True, "rise_m": 3.0, "held": False}  # clipped: not a lift
  resting = {"finite": True, "rise_m": 0.0, "held": False}
  blown = {"finite": False, "rise_m": None}
  low_held = {"finite": True, "rise_m": 0.03, "held": True}
  assert gs.score(held) == pytest.approx(0.11 - 0.005)  # no fingertip on it: SAD counts as 50
  assert gs.score(thrown) == pytest.approx(0.02 - 0.005)  # a throw counts as 2 cm at most
  assert gs.score(held) > gs.score(low_held) > gs.score(thrown) > gs.score(resting)
  assert gs.score(resting) > gs.score(blown) == -1.0
  # nothing moved: the samples with more fingertips on it, nearer the part, rank first
  touching = dict(resting, touching_closed=3, sad_closed_cm=2.0)
  near = dict(resting, touching_closed=3, sad_closed_cm=1.0)
  assert gs.score(near) > gs.score(touching) > gs.score(resting)
  assert gs.score(touching) < gs.score(thrown)


def test_finger_strength_scales_the_servo_force_and_its_limit():
  xml = """<mujoco><worldbody><body><joint name="j" axis="0 1 0"/><geom size=".01"/>
  </body></worldbody><actuator><position joint="j" kp="2" forcerange="-1 1"/>
  <position joint="j" kp="3"/></actuator></mujoco>"""
  forces = []
  for strength in (1.0, 2.0):
    m = mujoco.MjModel.from_xml_string(xml)
    gs.scale_fingers(m, np.array([0]), strength)
    d = mujoco.MjData(m)
    d.qpos[0] = 0.2
    d.ctrl[:] = [0.2, 0.2]  # at the target: no force, whatever the gain
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.actuator_force, [0.0, 0.0], atol=1e-12)
    d.ctrl[:] = [0.4, 0.2]
    mujoco.mj_forward(m, d)
    forces.append(d.actuator_force.copy())
    d.ctrl[:] = [5.0, 0.0]  # far past the limit: clamped at the scaled range
    mujoco.mj_forward(m, d)
    assert d.actuator_force[0] == pytest.approx(strength)
  np.testing.assert_allclose(forces[0], [0.4, 0.0])
  np.testing.assert_allclose(forces[1], [0.8, 0.0])  # the other servo is left alone


def test_summarise_counts_finds_and_finds_on_the_part():
  rows = [{"row": 0, "found": True, "found_at": 10, "pseudo_pose_lifted": False,
           "best_rise_m": 0.08, "best_sad_cm": 2.0},
          {"row": 1, "found": True, "found_at": 30, "pseudo_pose_lifted": True,
           "best_rise_m": 0.10, "best_sad_cm": 7.0},
          {"row": 2, "found": False, "found_at": None, "pseudo_pose_lifted": False,
           "best_rise_m": 0.01, "best_sad_cm": None}]
  table = gs.summarise(rows, ["kettle"] * 3, ["handle", "handle", "body"])
  assert table["kettle:handle"] == {"rows": 2, "pseudo_pose_lifted": 1, "found": 2,
                                    "found_on_part": 1, "median_rollouts_found": 20.0,
                                    "median_best_rise_cm": pytest.approx(9.0)}
  assert table["kettle:body"]["found"] == 0
  assert gs.parse_args([str(_PATH.parent), "/tmp/out", "--population", "4"]).elites == 1
  assert table["kettle:body"]["median_rollouts_found"] is None
  args = gs.parse_args([str(_PATH.parent), "/tmp/out"])
  text = gs.markdown(table, args)
  assert "| kettle:handle | 2 | 1 | 2 | 1 | 20 | 9.0 |" in text


@pytest.mark.parametrize("argv, message", [
    (["--population", "4", "--elites", "4"], "elites"),
  (["--population", "1"], "elites"),
    (["--finger-strength", "0"], "finger-strength"),
])
def test_bad_search_settings_are_named(argv, message, capsys):
  with pytest.raises(SystemExit):
    gs.parse_args([str(_PATH.parent), "/tmp/out", *argv])
  assert message in capsys.readouterr().err


class _FakeEnv:
  """What search_row reads of a LiftEnv: the row's model, the finger servos, the pose."""

  def __init__(self, xml):
    self._xml = xml
    self.mass_scales = []
    self.index = types.SimpleNamespace(finger_ctrl=np.array([0]))
    self.bank = types.SimpleNamespace(pseudo_h=np.zeros((1, 7)))

  def mj_model_for_row(self, row, mass_scale=1.0):
    self.mass_scales.append(mass_scale)
    return mujoco.MjModel.from_xml_string(self._xml)


def test_search_row_scales_through_the_env_and_keeps_the_lift_it_stops_at(monkeypatch):
  """The mass goes through env.mj_model_for_row (so mj_setConst sees it); the
  row's grasp is the lift that ended the search, even when the shaping terms
  scored an earlier, unlifted sample higher."""
  env = _FakeEnv("""<mujoco><worldbody><body><joint name="j" axis="0 1 0"/>
    <geom size=".01"/></body></worldbody>
    <actuator><position joint="j" kp="2" forcerange="-1 1"/></actuator></mujoco>""")
  calls, kps = [], []

  def fake_lift(env_, row, state, ra, h=None, m=None):
    calls.append(np.array(h))
    kps.append(float(m.actuator_gainprm[0, 0]))
    n = len(calls)
    base = {"finite": True, "held": True, "touching_closed": 5, "sad_closed_cm": 0.0,
            "sad_cm": 1.0, "touching": 5}
    if n == 2:  # high shaping, just short of a lift
      return {**base, "rise_m": 0.049, "lifted": False}
    if n == 3:  # a lift with little shaping: scores below sample 2
      return {**base, "rise_m": 0.051, "lifted": True, "touching_closed": 0,
              "sad_closed_cm": 50.0, "sad_cm": 20.0}
    return {**base, "rise_m": 0.0, "held": False, "lifted": False}

  monkeypatch.setattr(gs.ppl, "scripted_lift", fake_lift)
  a = gs.parse_args([str(_PATH.parent), "/tmp/out", "--population", "4", "--iterations", "2",
                     "--mass-scale", "0.25", "--finger-strength", "3"])
  ra = types.SimpleNamespace(opt={}, squeeze=0.6, preshape=0.0)
  out = gs.search_row(env, 0, None, a, ra, np.random.default_rng(0))
  assert env.mass_scales == [0.25]
  assert kps == [6.0] * 3  # scaled once, reused by every rollout
  assert out["found"] and out["found_at"] == 3 and out["rollouts"] == 3
  assert out["best_rise_m"] == 0.051 and out["best_sad_cm"] == 20.0
  np.testing.assert_allclose(np.array(out["best_theta"])[:6], calls[2][:6])


def _kettle_like(bar_x=0.12, bar_r=0.009):
  """(handle verts, body verts): a vertical cylinder body at the origin and a
  C-shaped handle on +x whose outer bar (a tube of radius bar_r) is at bar_x."""
  theta = np.linspace(0, 2 * np.pi, 24, endpoint=False)
  z = np.linspace(0.0, 0.15, 16)
  body = np.stack([0.07 * np.cos(theta)[:, None].repeat(16, 1),
                   0.07 * np.sin(theta)[:, None].repeat(16, 1),
                   z[None].repeat(24, 0)], -1).reshape(-1, 3)
  # centreline: out from the body at z 0.04, up the bar, back in at z 0.13
  line = ([np.array([x, 0.0, 0.04]) for x in np.linspace(0.07, bar_x, 6)]
          + [np.array([bar_x, 0.0, zz]) for zz in np.linspace(0.04, 0.13, 12)]
          + [np.array([x, 0.0, 0.13]) for x in np.linspace(bar_x, 0.07, 6)])
  ring = [np.array([np.cos(t), np.sin(t), 0.0]) for t in theta[::3]]
  handle = []
  for p in line:
    for u in ring:  # a tube cross-section in the plane normal to the bar's axis
      handle.append(p + bar_r * u)
  return np.array(handle), body


def test_handle_bar_is_the_outer_upright_of_the_loop():
  handle, body = _kettle_like()
  centre, axis, n, radius = gs.handle_bar(handle, body)
  np.testing.assert_allclose(n, [1.0, 0.0, 0.0], atol=1e-9)
  np.testing.assert_allclose(np.abs(axis), [0.0, 0.0, 1.0], atol=1e-6)
  assert axis[2] > 0
  assert centre[0] == pytest.approx(0.12, abs=0.002)
  assert 0.04 < centre[2] < 0.13
  assert radius == pytest.approx(0.009, abs=0.002)
  with pytest.raises(ValueError, match="centred"):
    gs.handle_bar(body + [0.0, 0.0, 0.2], body)
  # a pan's straight handle, sticking out along +x: nothing to hook
  stick = np.stack([np.linspace(0.1, 0.3, 40), 0.01 * np.sin(np.arange(40)),
                    0.01 * np.cos(np.arange(40))], -1)
  with pytest.raises(ValueError, match="not a loop handle"):
    gs.handle_bar(stick, body)


def test_hook_poses_put_the_palm_on_the_bar_facing_the_body():
  """MuJoCo C kinematics of the Shadow Hand at the two hook poses (open
  fingers): the palm normal points at the body, the knuckle line runs along
  the bar, and the bar's outer face lies a standoff in front of the point a
  share g along the open fingers. Checks the angle convention against C."""
  from second_grasp_jax.ik import init, kinematics
  kin = kinematics.load_kinematics("shadow")
  m = kin.model
  d = mujoco.MjData(m)
  tips = init.open_fingertips_palm_frame(kin)
  thumb = kin.spec.thumb_index
  handle, body = _kettle_like()
  centre, axis, n, radius = gs.handle_bar(handle, body)
  g, standoff, turn = 0.45, 0.005, 0.35
  mid = gs.finger_mid_range(m, np.arange(6, m.nq))
  poses = gs.hook_poses(centre, axis, n, radius, tips, thumb, mid, g, standoff, turn)
  assert len(poses) == 4
  site_ids = [m.site(s).id for s in kin.spec.fingertip_sites]
  ups = []
  for h, side in zip(poses, (1, -1, 1, -1)):
    n_t = gs._rot_z(side * turn) @ n  # pylint: disable=protected-access
    d.qpos[:6] = h[:6]
    d.qpos[6:] = kin.spec.default_qpos[6:]
    mujoco.mj_kinematics(m, d)
    tips_world = d.site_xpos[site_ids]
    others = np.delete(tips_world, thumb, axis=0)
    # the open fingers' mean pad, and the point g of the way back to the knuckles
    rot = init.matrix_from_euler_xyz(np.asarray(h[3:6]))
    rot = np.asarray(rot)
    np.testing.assert_allclose(rot[:, 2], -n_t, atol=1e-5)  # palm normal at the body, turned
    assert abs(h[4]) < np.pi / 2 - 0.3  # off the X-Y-Z angles' gimbal lock
    assert abs(rot[:, 1] @ axis) == pytest.approx(1.0, abs=1e-5)
    t = np.delete(tips, thumb, axis=0).mean(0)
    # C's fingertips equal the palm-frame tips carried by (wrist, rot)
    np.testing.assert_allclose(others, h[:3] + np.delete(tips, thumb, 0) @ rot.T, atol=1e-5)
    grip = h[:3] + rot @ np.array([g * t[0], t[1], t[2]])
    np.testing.assert_allclose(grip, centre + n_t * (radius + standoff), atol=1e-6)
    # the open fingers lie across the bar, on its outside, not through it
    assert np.all((others - centre) @ n_t > radius)
    ups.append(tips_world[thumb][2] - others.mean(0)[2])
  assert ups[0] * ups[1] > 0 and ups[2] * ups[3] > 0 and ups[0] * ups[2] < 0  # thumb up, down
  np.testing.assert_allclose(poses[0][6:], mid)


def test_finger_mid_range_follows_the_qpos_addresses():
  """A free joint first (7 qpos, 1 joint): the finger joints' qpos addresses
  are not their joint ids."""
  m = mujoco.MjModel.from_xml_string("""<mujoco><compiler angle="radian"/><worldbody>
    <body><freejoint/><geom size=".01"/></body>
    <body><joint name="a" axis="1 0 0" range="0 1"/><geom size=".01"/>
      <body><joint name="b" axis="1 0 0" range="-0.5 0.1"/><geom size=".01"/></body></body>
    </worldbody></mujoco>""")
  np.testing.assert_allclose(gs.finger_mid_range(m, np.array([8, 7])), [-0.2, 0.5])


def test_turned_pose_turns_in_the_palm_frame_even_at_the_gimbal_lock():
  from second_grasp_jax.ik import init
  at_lock = np.array([0.1, 0.2, 0.3, np.pi / 2, -np.pi / 2, 0.0, 0.7])
  r0 = np.asarray(init.matrix_from_euler_xyz(at_lock[3:6]))
  same = gs.turned_pose(at_lock, np.zeros(8))
  np.testing.assert_allclose(np.asarray(init.matrix_from_euler_xyz(same[3:6])), r0, atol=1e-6)
  turns = []
  for k in range(3):
    theta = np.zeros(8)
    theta[:3] = [0.01, -0.02, 0.03]
    theta[3 + k] = 0.2
    h = gs.turned_pose(at_lock, theta)
    np.testing.assert_allclose(h[:3], at_lock[:3] + theta[:3])
    assert h[6] == 0.7  # the fingers are left alone
    rel = r0.T @ np.asarray(init.matrix_from_euler_xyz(h[3:6]), np.float64)
    want = np.eye(3)
    c, s_ = np.cos(0.2), np.sin(0.2)
    i, j = [(1, 2), (2, 0), (0, 1)][k]  # the turn about palm axis k
    want[i, i] = want[j, j] = c
    want[i, j], want[j, i] = -s_, s_
    np.testing.assert_allclose(rel, want, atol=1e-5)
    turns.append(rel)
  # three different rotations: the angle offsets would give two about one axis here
  assert min(np.linalg.norm(turns[a] - turns[b]) for a, b in ((0, 1), (0, 2), (1, 2))) > 0.1


_ONE_SERVO = """<mujoco><worldbody><body><joint name="j" axis="0 1 0"/>
    <geom size=".01"/></body></worldbody>
    <actuator><position joint="j" kp="2"/></actuator></mujoco>"""


def test_search_row_starts_from_the_best_of_several_starts(monkeypatch):
  env = _FakeEnv(_ONE_SERVO)
  poses = []

  def fake_lift(env_, row, state, ra, h=None, m=None):
    poses.append(np.array(h))
    up = float(h[0])  # the second start rises more; nothing is lifted
    return {"finite": True, "held": False, "lifted": False, "rise_m": 0.01 * up}

  monkeypatch.setattr(gs.ppl, "scripted_lift", fake_lift)
  a = gs.parse_args([str(_PATH.parent), "/tmp/out", "--population", "3", "--iterations", "1"])
  ra = types.SimpleNamespace(opt={}, squeeze=0.6, preshape=0.0)
  starts = [np.full(7, 1.5), np.full(7, 0.5), np.full(7, 1.0)]  # the best comes first
  out = gs.search_row(env, 0, None, a, ra, np.random.default_rng(0), starts)
  assert out["start_index"] == 0 and out["start_pose"] == starts[0].tolist()
  assert out["rollouts"] == 3 + 3 and not out["found"]
  # the samples are offsets of the chosen start's wrist, its fingers kept
  for h in poses[3:]:
    np.testing.assert_array_equal(h[6:], starts[0][6:])
    assert np.all(np.abs(h[:6] - starts[0][:6]) <= gs.UPPER[:6] + 1e-12)


def test_a_start_that_lifts_ends_the_search(monkeypatch):
  env = _FakeEnv(_ONE_SERVO)
  tried = []

  def fake_lift(env_, row, state, ra, h=None, m=None):
    tried.append(float(h[0]))
    lifted = float(h[0]) == 2.0
    return {"finite": True, "held": lifted, "lifted": lifted, "rise_m": 0.06 if lifted else 0.0}

  monkeypatch.setattr(gs.ppl, "scripted_lift", fake_lift)
  a = gs.parse_args([str(_PATH.parent), "/tmp/out", "--population", "3"])
  ra = types.SimpleNamespace(opt={}, squeeze=0.6, preshape=0.0)
  starts = [np.full(7, 1.0), np.full(7, 2.0), np.full(7, 3.0)]
  out = gs.search_row(env, 0, None, a, ra, np.random.default_rng(0), starts)
  assert tried == [1.0, 2.0]  # the third start is never tried
  assert out["found"] and out["found_at"] == 2 and out["rollouts"] == 2
  assert out["start_index"] == 1 and out["best_theta"] == gs.START.tolist()


def test_hook_settings_join_the_run_settings_only_when_used():
  plain = gs.settings_of(gs.parse_args([str(_PATH.parent), "/tmp/out"]))
  assert not {"start", "grip_share", "hook_turn", "approach"} & set(plain)
  hook = gs.settings_of(gs.parse_args([str(_PATH.parent), "/tmp/out", "--start", "hook",
                                       "--approach", "0.08"]))
  assert hook["start"] == "hook" and hook["approach"] == 0.08 and hook["grip_share"] == 0.45
  assert hook["hook_turn"] == 0.35
  with pytest.raises(SystemExit):
    gs.parse_args([str(_PATH.parent), "/tmp/out", "--start", "hook", "--max-extent", "0.15"])
