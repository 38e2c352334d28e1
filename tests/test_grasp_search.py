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
