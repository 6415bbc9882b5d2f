"""examples/mujoco_arm.py: thelen.Muscles coupled to a MuJoCo arm whose
tendons MuJoCo routes. With prescribed joint motion the muscles' forces equal
thelen.simulate on the same tendon lengths; the free arm under constant
excitation comes to rest, held by its muscles against gravity."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

import thelen

mujoco = pytest.importorskip("mujoco", reason="the MuJoCo example needs the mujoco wheel (pip install thelen[mujoco]), not installable here")

_spec = importlib.util.spec_from_file_location("mujoco_arm", Path(__file__).resolve().parents[1] / "examples" / "mujoco_arm.py")
arm = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(arm)


@pytest.fixture(scope="module")
def model():
    return arm.build_model()


def test_fibers_are_optimal_at_the_rest_pose(model):
    np.testing.assert_array_equal(model.qpos0, [0.0, np.pi / 2])  # the upper arm hanging, the elbow at 90 degrees
    rest = arm.rest_tendon_lengths(model)
    p = arm.arm_params(model)
    assert p.formulation == "opensim4"
    np.testing.assert_allclose(p.tendon_slack_length + p.optimal_fiber_length * np.cos(p.pennation_angle_at_optimal), rest,
                               rtol=1e-14)
    assert np.all(p.tendon_slack_length > 0.05)


def test_moment_arms_have_the_muscles_signs_over_the_range(model):
    """A flexor shortens as its joint flexes (d length / d angle < 0), an extensor lengthens; each crosses one joint."""
    data = mujoco.MjData(model)
    jac = np.empty((model.ntendon, model.nv))
    sign = np.array([[-1, 0], [1, 0], [0, -1], [0, 1]])
    for qs in np.linspace(*model.jnt_range[0], 9):
        for qe in np.linspace(*model.jnt_range[1], 9):
            arm.tendon_lengths_at(model, [qs, qe], data=data)
            if data.ten_J.size == jac.size:  # MuJoCo < 3.3 keeps it dense
                jac[:] = data.ten_J.reshape(jac.shape)
            else:
                mujoco.mju_sparse2dense(jac, data.ten_J, model.ten_J_rownnz, model.ten_J_rowadr, model.ten_J_colind)
            assert np.all((jac * sign)[sign != 0] > 0.004) and np.all(np.abs(jac[sign == 0]) < 1e-12), (qs, qe, jac)


@pytest.mark.parametrize("integrator", ["Euler", "implicit", "implicitfast"])
def test_mj_step_leaves_the_tendon_lengths_and_speeds_of_the_step_start(integrator):
    """What coupled_step relies on: after mj_step, data.ten_length / ten_velocity are those of the state it
    started from (for these integrators; RK4 is refused)."""
    model = arm.build_model(arm.ARM_XML.replace('integrator="Euler"', f'integrator="{integrator}"'))
    data = mujoco.MjData(model)
    q0, v0 = np.array([0.3, 1.2]), np.array([-1.0, 2.0])
    data.qpos[:], data.qvel[:] = q0, v0
    data.ctrl[:] = -100.0
    mujoco.mj_step(model, data)
    assert not np.allclose(data.qpos, q0)
    length, speed = arm.tendon_lengths_at(model, q0, v0)
    np.testing.assert_allclose(data.ten_length, length, rtol=1e-14)
    np.testing.assert_allclose(data.ten_velocity, speed, rtol=1e-12, atol=1e-15)
    if integrator == "Euler":
        rk4 = arm.build_model(arm.ARM_XML.replace('integrator="Euler"', 'integrator="RK4"'))
        m = arm.arm_muscles(rk4, arm.rest_tendon_lengths(rk4))
        with pytest.raises(ValueError, match="model.opt.integrator: coupled_step needs Euler, implicit or implicitfast"):
            arm.coupled_step(rk4, mujoco.MjData(rk4), m, 0.1, np.zeros(4))


def test_prescribed_motion_forces_equal_simulate_on_the_same_lengths(model):
    """Kinematics only: the joints follow known functions, MuJoCo routes the tendons at each step's time,
    and Muscles steps through those lengths. Muscles takes the speed at the step start and ramps the length
    at it; the secant speed (l[k+1] - l[k]) / dt makes that ramp the straight line between the knots, i.e.
    exactly Signal.linear through the sampled lengths, so the forces equal thelen.simulate of it (the
    excitation held on each step: Signal.steps) to the tolerance. MuJoCo's own ten_velocity (what the coupled
    loop passes) is the derivative of ten_length, and stepping with it lands within O(dt^2) of the knots."""
    dt = model.opt.timestep
    t = np.arange(301) * dt
    w = 2 * np.pi * np.array([2.0, 3.0])
    amp, phase = np.array([0.4, 0.5]), np.array([0.0, 1.0])
    lengths, speeds = arm.prescribed_motion(model, lambda s: model.qpos0 + amp * np.sin(w * s + phase) - amp * np.sin(phase),
                                            lambda s: amp * w * np.cos(w * s + phase), t)
    assert np.ptp(lengths, axis=0).min() > 0.01  # every muscle-tendon unit moves by more than 1 cm
    tk = t[:-1]
    u = np.full((4, tk.size), 0.05)
    u[0, (tk > 0.05) & (tk < 0.15)] = 0.8
    u[2, (tk > 0.10) & (tk < 0.20)] = 1.0
    u[3, tk > 0.18] = 0.5

    def run(speed_of):
        m = arm.arm_muscles(model, lengths[0], activation=0.05, rtol=1e-10)
        l0 = m.fiber_length
        force = np.empty((t.size - 1, 4))
        fiber = np.empty((t.size - 1, 4))
        for k in range(t.size - 1):
            force[k] = m.step(dt, u[:, k], lengths[k], speed_of(k))
            fiber[k] = m.fiber_length
        np.testing.assert_allclose(m.time, t[-1], rtol=1e-12)
        return l0, force, fiber

    l0, force, fiber = run(lambda k: (lengths[k + 1] - lengths[k]) / dt)  # the secant speed
    exc = thelen.Signal.steps(t, np.concatenate([u[:, :1], u], axis=1))
    r = thelen.simulate(arm.arm_params(model), t, exc, thelen.Signal.linear(t, lengths.T), initial_activation=0.05,
                        initial_fiber_length=l0, rtol=1e-10)
    assert r.success, r.status
    scale = np.abs(r.tendon_force).max()
    assert scale > 100.0
    assert np.abs(force - r.tendon_force[:, 1:].T).max() / scale < 1e-8  # measured 3.7e-14
    np.testing.assert_allclose(fiber, r.fiber_length[:, 1:].T, rtol=1e-9, atol=0)

    # MuJoCo's ten_velocity is d(ten_length)/dt: the mean of the speeds at both ends is the secant to O(dt^2)
    secant = np.diff(lengths, axis=0) / dt
    assert np.abs(0.5 * (speeds[1:] + speeds[:-1]) - secant).max() < 1e-3 * np.abs(speeds).max()
    # the coupled loop's input, the speed at the step start, tracks the same forces closely
    _, force_v, _ = run(lambda k: speeds[k])
    assert np.abs(force_v - r.tendon_force[:, 1:].T).max() / scale < 5e-3  # measured 4.6e-4


def test_free_arm_under_constant_excitation_comes_to_rest(model):
    run = arm.simulate_arm(arm.DEFAULT_EXCITATION, 3.0, model=model)
    assert run.t.size == 3001
    for x in (run.qpos, run.qvel, run.tendon_force, run.activation, run.fiber_length):
        assert np.all(np.isfinite(x))
    assert np.all(run.tendon_force >= 0) and run.tendon_force.max() < 2 * arm.arm_params(model).max_isometric_force.max()
    assert np.abs(run.qpos[-1] - run.qpos[0]).max() > 0.2  # it moved
    assert np.abs(run.qvel[run.t >= 2.5]).max() < 5e-3  # and came to rest (rad/s; measured 5.3e-4)
    lo, hi = model.jnt_range.T
    assert np.all(run.qpos[-1] > lo + 0.05) and np.all(run.qpos[-1] < hi - 0.05)  # held by the muscles, not by a joint limit
    # at rest the muscles' joint torques (ctrl = -tendon force) balance gravity and the joints' damping is idle
    data = mujoco.MjData(model)
    data.qpos[:] = run.qpos[-1]
    data.ctrl[:] = -run.tendon_force[-1]
    mujoco.mj_forward(model, data)
    gravity = data.qfrc_bias.copy()
    assert np.abs(gravity).min() > 0.1
    np.testing.assert_allclose(data.qfrc_actuator, gravity, rtol=1e-3, atol=0)  # measured 1.6e-5


def test_a_pulling_muscle_moves_its_joint_its_way(model):
    """The sign: ctrl = -tendon force; flexors excited flex both joints, extensors extend them."""
    flex = arm.simulate_arm([1.0, 0.01, 1.0, 0.01], 0.3, model=model)
    ext = arm.simulate_arm([0.01, 1.0, 0.01, 1.0], 0.3, model=model)
    assert np.all(flex.qpos[-1] > flex.qpos[0] + 0.1)
    assert np.all(ext.qpos[-1] < ext.qpos[0] - 0.1)


def test_coupled_step_applies_minus_the_tendon_forces(model):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    m = arm.arm_muscles(model, data.ten_length.copy(), activation=0.3)
    force = arm.tendon_force_now(m, data.ten_length)
    applied = force.copy()
    assert np.all(applied > 0)
    out = arm.coupled_step(model, data, m, 0.8, force)  # the excitation up: the forces rise over the step
    assert out is force and np.all(force > applied)
    np.testing.assert_array_equal(data.actuator_force, -applied)
    assert m.time == pytest.approx(data.time, rel=1e-12)


def test_main_prints_the_settled_arm(capsys):
    assert arm.main(["--duration", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "500 steps of 1 ms" in out and "elbow_extensor" in out
    assert arm.main(["--duration", "0"]) == 1
    assert "duration must be at least one step" in capsys.readouterr().err


def test_bad_arguments_are_refused_by_name(model):
    for kw, match in [({"excitation": [0.1, 0.2]}, "excitation: expected one number or 4"),
                      ({"excitation": 1.5}, r"excitation: each must be in \[0, 1\]"),
                      ({"excitation": 0.1, "duration": float("nan")}, "duration must be at least one step"),
                      ({"excitation": 0.1, "duration": 1e-5}, "duration must be at least one step")]:
        kw.setdefault("duration", 0.01)
        with pytest.raises(ValueError, match=match):
            arm.simulate_arm(model=model, **kw)
    with pytest.raises(ValueError, match="xml: expected the tendons"):
        arm.build_model(arm.ARM_XML.replace('spatial name="elbow_extensor"', 'spatial name="triceps"')
                        .replace('tendon="elbow_extensor"', 'tendon="triceps"'))
