"""Every reward term of Eq 21-30 against a hand-computed value."""

import math

import jax.numpy as jnp
import pytest

from mjx_assembly.env import kinematics, rewards
from mjx_assembly.env.config import EnvConfig

CFG = EnvConfig(task="square")
VS = 2 * (0.025 + 0.0008)  # σ·φ, Table 3 and Sec 3.5.2
EYE = jnp.eye(3)


def _rz(deg):
    a = math.radians(deg)
    return jnp.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1.0]])


def _terms(tip, rot=EYE, config=CFG, joint_step=jnp.zeros(6), success=False, collision=False,
           left=False):
    geo = rewards.geometry(jnp.asarray(tip, jnp.float32), rot, jnp.zeros(3), EYE, config)
    terms, parts = rewards.reward_terms(geo, joint_step, jnp.asarray(success), jnp.asarray(collision),
                                        jnp.asarray(left), jnp.zeros(()), config)
    return geo, {k: float(v) for k, v in terms.items()}, {k: float(v) for k, v in parts.items()}


def test_virtual_space_radius():
    assert CFG.virtual_space_radius == pytest.approx(VS)
    assert EnvConfig(task="round").virtual_space_radius == pytest.approx(2 * 0.0408)


def test_above_hole_inside_virtual_space():
    geo, t, p = _terms([0.003, 0.004, 0.02])
    r_l = 1 - 0.005 / VS                      # Eq 24
    r_z = 0.5 * (1 - 0.02 / VS)                # Eq 25, λ = 0.5
    assert p["r_L"] == pytest.approx(r_l, rel=1e-5)
    assert p["r_z"] == pytest.approx(r_z, rel=1e-5)
    assert p["r_in"] == 0.0
    assert t["R_1"] == pytest.approx(r_l + r_z, rel=1e-5)   # Eq 27, above the entrance
    assert t["R_2"] == pytest.approx(math.pi, rel=1e-6)     # Eq 29, aligned
    assert t["R_g"] == t["R_F"] == t["R_workspace"] == 0.0


def test_inside_bore_uses_insertion_reward():
    _, t, p = _terms([0.0, 0.0, -0.05])
    r_in = math.exp(1 - 0.05 / 0.095)          # Eq 26 as printed
    assert p["r_in"] == pytest.approx(r_in, rel=1e-5)
    assert t["R_1"] == pytest.approx(1.0 + r_in, rel=1e-5)
    # 90 mm deep lies outside the 51.6 mm sphere, but the bore counts as inside the virtual space.
    _, t_deep, _ = _terms([0.0, 0.0, -0.09])
    assert t_deep["R_1"] == pytest.approx(1.0 + math.exp(1 - 0.09 / 0.095), rel=1e-5)
    increasing = CFG.replace(insertion_reward="increasing")
    _, _, p_inc = _terms([0.0, 0.0, -0.05], config=increasing)
    assert p_inc["r_in"] == pytest.approx(math.exp(0.05 / 0.095), rel=1e-5)


def test_outside_virtual_space_pays_no_shaping():
    _, t, p = _terms([0.0, 0.04, 0.04])  # 56.6 mm from the entrance > VS
    assert t["R_1"] == 0.0 and t["R_2"] == 0.0 and p["in_virtual_space"] == 0.0


def test_orientation_reward_eq29():
    _, t, _ = _terms([0.0, 0.0, 0.01], rot=_rz(30))
    # |q_M . q_G| = cos(15°), so R_2 = π − 15° in radians.
    assert t["R_2"] == pytest.approx(math.pi - math.radians(15), rel=1e-5)


def test_angle_penalty_eq23():
    step = jnp.full(6, 0.01)
    _, t, _ = _terms([0.0, 0.3, 0.3], joint_step=step)
    assert t["R_theta"] == pytest.approx(-math.log(0.06 + 1), rel=1e-6)
    # At the 3° limit on all six joints the paper quotes R_θ = 0.273.
    _, t_max, _ = _terms([0.0, 0.3, 0.3], joint_step=jnp.full(6, math.radians(3)))
    assert -t_max["R_theta"] == pytest.approx(math.log(6 * math.radians(3) + 1), rel=1e-6)
    assert -t_max["R_theta"] == pytest.approx(0.273, abs=0.002)


def test_terminal_rewards():
    _, t, _ = _terms([0.0, 0.0, 0.01], success=True)
    assert t["R_g"] == 100.0
    _, t, _ = _terms([0.0, 0.0, 0.01], collision=True, left=True)
    assert t["R_F"] == -100.0 and t["R_workspace"] == 0.0   # charged once
    _, t, _ = _terms([0.0, 0.0, 0.01], left=True)
    assert t["R_workspace"] == -100.0


def test_success_condition_eq21():
    ok = rewards.geometry(jnp.array([0.0002, 0.0, -0.096]), EYE, jnp.zeros(3), EYE, CFG)
    assert bool(rewards.is_success(ok, CFG))
    shallow = rewards.geometry(jnp.array([0.0, 0.0, -0.05]), EYE, jnp.zeros(3), EYE, CFG)
    assert not bool(rewards.is_success(shallow, CFG))
    turned = rewards.geometry(jnp.array([0.0, 0.0, -0.096]), _rz(90), jnp.zeros(3), EYE, CFG)
    assert not bool(rewards.is_success(turned, CFG))   # paper: full quaternion


def test_symmetric_orientation_variant():
    sym = CFG.replace(symmetric_orientation=True)
    geo = rewards.geometry(jnp.array([0.0, 0.0, -0.096]), _rz(90), jnp.zeros(3), EYE, sym)
    assert float(geo.orientation_error) == pytest.approx(0.0, abs=1e-3)
    assert bool(rewards.is_success(geo, sym))
    geo45 = rewards.geometry(jnp.array([0.0, 0.0, 0.0]), _rz(45), jnp.zeros(3), EYE, sym)
    assert float(geo45.orientation_error) == pytest.approx(math.radians(45), rel=1e-4)
    round_sym = EnvConfig(task="round", symmetric_orientation=True)
    geo_r = rewards.geometry(jnp.zeros(3), _rz(123), jnp.zeros(3), EYE, round_sym)
    assert float(geo_r.orientation_error) == pytest.approx(0.0, abs=1e-3)


def test_tilted_hole_measures_in_hole_frame():
    tilt = kinematics.quaternion_to_rotation(kinematics.axis_angle_quaternion([1.0, 0, 0], math.radians(45)))
    tip = tilt @ jnp.array([0.0, 0.0, -0.03])
    geo = rewards.geometry(tip, tilt, jnp.zeros(3), tilt, CFG)
    assert float(geo.depth) == pytest.approx(0.03, rel=1e-5)
    assert float(geo.lateral) == pytest.approx(0.0, abs=1e-6)


def test_collision_rate_thresholds():
    prev = jnp.zeros(6)
    assert not bool(rewards.collision_detected(jnp.array([4.9, 0, 0, 0, 0, 0]), prev, CFG))
    assert bool(rewards.collision_detected(jnp.array([0, -5.1, 0, 0, 0, 0]), prev, CFG))   # 51 N/s
    assert not bool(rewards.collision_detected(jnp.array([0, 0, 0, 0.049, 0, 0]), prev, CFG))
    assert bool(rewards.collision_detected(jnp.array([0, 0, 0, 0, 0, 0.051]), prev, CFG))  # 0.51 N·m/s


def test_potential_shaping_telescopes():
    shaped = CFG.replace(shaping_potential=1.0, gamma=1.0)
    g1 = rewards.geometry(jnp.array([0.0, 0.1, 0.1]), EYE, jnp.zeros(3), EYE, shaped)
    g2 = rewards.geometry(jnp.array([0.0, 0.05, 0.05]), EYE, jnp.zeros(3), EYE, shaped)
    terms, _ = rewards.reward_terms(g2, jnp.zeros(6), jnp.asarray(False), jnp.asarray(False),
                                    jnp.asarray(False), rewards.potential(g1, shaped), shaped)
    expected = (-float(g2.distance) + float(g1.distance)) / VS
    assert float(terms["shaping"]) == pytest.approx(expected, rel=1e-5)


def test_success_value_bonus_outweighs_hovering():
    bonus = CFG.replace(success_value_bonus=True, gamma=0.99)
    _, t, _ = _terms([0.0, 0.0, 0.01], config=bonus, success=True)
    hover_forever = (1 + math.e + math.pi) * 0.99 / 0.01
    assert t["R_g"] == pytest.approx(100 + hover_forever, rel=1e-5)


def test_step_reward_weight_scales_r1_r2_and_the_hover_bonus():
    tip = [0.0, 0.0, -0.05]
    _, full, _ = _terms(tip)
    half = CFG.replace(step_reward_weight=0.5)
    _, t, _ = _terms(tip, config=half)
    assert t["R_1"] == pytest.approx(0.5 * full["R_1"], rel=1e-6)
    assert t["R_2"] == pytest.approx(0.5 * full["R_2"], rel=1e-6)
    none = CFG.replace(step_reward_weight=0.0, success_value_bonus=True)
    _, t0, _ = _terms(tip, config=none, success=True)
    assert t0["R_1"] == t0["R_2"] == 0.0
    # Nothing is paid for hovering, so the success bonus that outweighs hovering vanishes too.
    assert t0["R_g"] == pytest.approx(100.0)
    with pytest.raises(ValueError, match="step_reward_weight"):
        CFG.replace(step_reward_weight=-1.0)
