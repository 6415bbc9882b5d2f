"""Compliant-tendon Thelen muscles in MuJoCo: a two-link arm moved by four
``thelen.Muscles`` (OpenSim 4.x's ``Thelen2003Muscle``, docs/opensim4.md)
whose paths MuJoCo routes as spatial tendons.

MuJoCo's own muscles have rigid tendons. Here MuJoCo keeps the skeleton and
the tendon geometry (sites, wrapping cylinders, lengths, speeds, moment arms)
and thelen integrates each muscle's activation and fiber length with its
elastic tendon. Each MuJoCo step:

1. ``mj_step`` applies the tendon forces of the muscles at the step's start
   t and integrates the arm to t + dt. It computes positions and velocities
   at t before integrating, so afterwards ``data.ten_length`` and
   ``data.ten_velocity`` still hold the tendon lengths and lengthening speeds
   at t (``data.time`` is t + dt by then). That holds for MuJoCo's Euler,
   implicit and implicitfast integrators, not for RK4 (which evaluates the
   model again inside the step): with RK4, call ``mj_fwdPosition`` and
   ``mj_fwdVelocity`` before ``mj_step`` and step the muscles with those.
2. ``Muscles.step(dt, excitation, data.ten_length, data.ten_velocity)``
   advances the muscles from t to t + dt, the excitation held and each
   muscle-tendon length ramped at its speed at t, and returns the tendon
   forces at t + dt: what the next ``mj_step`` applies.

Coupling decisions:

* Explicit, one evaluation each way per step, no iteration: both sides
  advance from the same instant t, each with the other's values at t (the
  arm with the muscles' tendon forces at t, the muscles with the tendon
  lengths and speeds at t). There is no one-step lag: the force applied over
  [t, t + dt] is the muscles' own at t, as for MuJoCo's built-in actuators.
  Within the step the muscles see the length extrapolated at the speed of t
  where the arm moves it along its (semi-implicit Euler) path; the two meet
  again at t + dt up to O(dt^2) in length. With prescribed motion and the
  secant speed the muscles see exactly the piecewise-linear length of the
  knots, and the forces equal ``thelen.simulate`` on it
  (``tests/test_mujoco_example.py``).
* Sign: a muscle pulls, it shortens its tendon. A MuJoCo actuator on a tendon
  with gain 1 applies ``ctrl`` along the tendon's length coordinate (positive
  lengthens it, the generalized force is ``ten_J^T ctrl``), so each actuator
  gets ``ctrl = -tendon_force`` (a tendon force is >= 0). MuJoCo's own
  muscles are negative for the same reason.
* Muscle parameters: each muscle is at its optimal fiber length and
  pennation at the rest pose, ``qpos0``: ``tendon_slack_length =
  L(qpos0) - optimal_fiber_length cos(pennation_angle_at_optimal)``, with
  ``L(qpos0)`` MuJoCo's routed tendon length there (``rest_tendon_lengths``).
* The muscles start in isometric equilibrium at the initial pose and
  activation (``thelen.Muscles(..., mtu_length=...)``).

Run it: ``python examples/mujoco_arm.py --help`` (needs ``pip install thelen[mujoco]``).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

import thelen

#: The muscles, in the order of the MJCF's tendons and actuators.
MUSCLE_NAMES = ("shoulder_flexor", "shoulder_extensor", "elbow_flexor", "elbow_extensor")

#: The command line's constant excitations: the shoulder flexor at 0.2 and the
#: others at 0.05 swing the arm forward at the shoulder while the forearm sinks,
#: and it comes to rest (held by its muscles against gravity) within 3 s.
DEFAULT_EXCITATION = (0.2, 0.05, 0.05, 0.05)

#: Per muscle: max isometric force (N), optimal fiber length (m), pennation angle at optimal (rad).
MUSCLE_PROPERTIES = {
    "shoulder_flexor": (800.0, 0.10, 0.10),
    "shoulder_extensor": (800.0, 0.10, 0.10),
    "elbow_flexor": (600.0, 0.12, 0.05),
    "elbow_extensor": (600.0, 0.10, 0.15),
}

# A planar two-link arm in the x-z plane, gravity along -z: the shoulder hinge
# fixed in the world, the elbow hinge at the end of the 0.3 m upper arm. Both
# hinges turn about -y, so a positive angle is flexion (the arm swinging
# forward, towards +x). At the rest pose qpos0 = (0, pi/2) the upper arm hangs
# down and the forearm points forward, the elbow flexed 90 degrees (the
# elbow's ref). Each muscle is a spatial tendon from an origin site to an
# insertion site; three of them wrap around a cylinder on a hinge's axis (a
# side site picks the side, so an extensor stays an extensor over the range),
# each crosses one joint. The actuators carry the muscles' forces: gain 1, no
# bias, no limits; ctrl = -tendon_force (see the sign convention above).
ARM_XML = """
<mujoco model="thelen two-link arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="Euler" gravity="0 0 -9.81"/>
  <default>
    <joint type="hinge" axis="0 -1 0" damping="0.05"/>
    <geom contype="0" conaffinity="0"/>
    <site size="0.004"/>
    <tendon width="0.003"/>
    <general dyntype="none" gaintype="fixed" biastype="none" gainprm="1" ctrllimited="false"/>
  </default>
  <worldbody>
    <geom name="shoulder_wrap" type="cylinder" zaxis="0 1 0" size="0.03 0.03"/>
    <site name="shoulder_flexor_origin" pos="0.015 0 0.07"/>
    <site name="shoulder_extensor_origin" pos="-0.015 0 0.07"/>
    <site name="shoulder_front" pos="0.04 0 0"/>
    <site name="shoulder_back" pos="-0.04 0 0"/>
    <body name="upper_arm">
      <joint name="shoulder" range="-0.6 1.6"/>
      <geom name="upper_arm" type="capsule" fromto="0 0 -0.02 0 0 -0.28" size="0.025" mass="2.0"/>
      <site name="shoulder_flexor_insertion" pos="0.02 0 -0.12"/>
      <site name="shoulder_extensor_insertion" pos="-0.02 0 -0.12"/>
      <site name="elbow_flexor_origin" pos="0.02 0 -0.05"/>
      <site name="elbow_extensor_origin" pos="-0.02 0 -0.05"/>
      <geom name="elbow_wrap" type="cylinder" pos="0 0 -0.3" zaxis="0 1 0" size="0.018 0.03" mass="0"/>
      <site name="elbow_back" pos="-0.03 0 -0.3"/>
      <body name="forearm" pos="0 0 -0.3">
        <joint name="elbow" range="0.1 2.4" ref="1.5707963267948966"/>
        <geom name="forearm" type="capsule" fromto="0.02 0 0 0.28 0 0" size="0.02" mass="1.5"/>
        <site name="elbow_flexor_insertion" pos="0.04 0 0.015"/>
        <site name="elbow_extensor_insertion" pos="-0.025 0 -0.02"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <spatial name="shoulder_flexor">
      <site site="shoulder_flexor_origin"/>
      <geom geom="shoulder_wrap" sidesite="shoulder_front"/>
      <site site="shoulder_flexor_insertion"/>
    </spatial>
    <spatial name="shoulder_extensor">
      <site site="shoulder_extensor_origin"/>
      <geom geom="shoulder_wrap" sidesite="shoulder_back"/>
      <site site="shoulder_extensor_insertion"/>
    </spatial>
    <spatial name="elbow_flexor">
      <site site="elbow_flexor_origin"/>
      <site site="elbow_flexor_insertion"/>
    </spatial>
    <spatial name="elbow_extensor">
      <site site="elbow_extensor_origin"/>
      <geom geom="elbow_wrap" sidesite="elbow_back"/>
      <site site="elbow_extensor_insertion"/>
    </spatial>
  </tendon>
  <actuator>
    <general name="shoulder_flexor" tendon="shoulder_flexor"/>
    <general name="shoulder_extensor" tendon="shoulder_extensor"/>
    <general name="elbow_flexor" tendon="elbow_flexor"/>
    <general name="elbow_extensor" tendon="elbow_extensor"/>
  </actuator>
</mujoco>
"""


def _mujoco() -> Any:
    """The ``mujoco`` module, or an ImportError naming the extra to install."""
    try:
        import mujoco
    except ImportError:
        raise ImportError("examples/mujoco_arm.py needs MuJoCo: pip install thelen[mujoco]") from None
    return mujoco


def build_model(xml: str = ARM_XML) -> Any:
    """The arm as a ``mujoco.MjModel`` (its tendons named as ``MUSCLE_NAMES``)."""
    mujoco = _mujoco()
    model = mujoco.MjModel.from_xml_string(xml)
    names = tuple(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TENDON, i) for i in range(model.ntendon))
    if names != MUSCLE_NAMES or model.nu != model.ntendon:
        raise ValueError(f"xml: expected the tendons {MUSCLE_NAMES}, each with one actuator, got {names} and {model.nu} actuators")
    return model


def tendon_lengths_at(model: Any, qpos: Any, qvel: Any = None, data: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo's routed tendon lengths (m) and lengthening speeds (m/s) at the
    joint angles ``qpos`` and speeds ``qvel`` (default 0): ``mj_forward``
    on ``data`` (a fresh ``MjData`` when None). Copies, shape (ntendon,)."""
    mujoco = _mujoco()
    data = mujoco.MjData(model) if data is None else data
    data.qpos[:] = qpos
    data.qvel[:] = 0.0 if qvel is None else qvel
    mujoco.mj_forward(model, data)
    return data.ten_length.copy(), data.ten_velocity.copy()


def rest_tendon_lengths(model: Any) -> np.ndarray:
    """The routed tendon lengths at the rest pose ``model.qpos0``, m."""
    return tendon_lengths_at(model, model.qpos0)[0]


def arm_params(model: Any) -> thelen.MuscleParams4:
    """The four muscles (``MUSCLE_PROPERTIES``, OpenSim 4.6's defaults
    otherwise), each at its optimal fiber length at the rest pose:
    ``tendon_slack_length = L(qpos0) - optimal_fiber_length
    cos(pennation_angle_at_optimal)``, L(qpos0) from ``rest_tendon_lengths``."""
    f_max, l_opt, alpha = (np.array(col) for col in zip(*(MUSCLE_PROPERTIES[n] for n in MUSCLE_NAMES)))
    slack = rest_tendon_lengths(model) - l_opt * np.cos(alpha)
    if np.any(slack <= 0):
        raise ValueError(f"tendon_slack_length: the routed lengths at qpos0 are too short for the fibers, slack {slack}")
    return thelen.MuscleParams4(max_isometric_force=f_max, optimal_fiber_length=l_opt, tendon_slack_length=slack,
                                pennation_angle_at_optimal=alpha)


def arm_muscles(model: Any, mtu_length: Any, activation: Any = 0.05, *, rtol: float = 1e-6, **options: Any) -> thelen.Muscles:
    """``thelen.Muscles`` for the arm, in isometric equilibrium at
    ``activation`` and the tendon lengths ``mtu_length`` (m), returning the
    tendon forces; ``options`` go to ``thelen.Muscles``."""
    return thelen.Muscles(arm_params(model), activation=activation, mtu_length=mtu_length, rtol=rtol,
                          outputs=("tendon_force",), names=MUSCLE_NAMES, **options)


def tendon_force_now(muscles: thelen.Muscles, mtu_length: Any) -> np.ndarray:
    """The tendon forces (N) of the muscles' current states at ``mtu_length``: what the first step applies."""
    return np.asarray(thelen.evaluate(muscles.params, muscles.activation, muscles.fiber_length, mtu_length).tendon_force,
                      dtype=np.float64)


def coupled_step(model: Any, data: Any, muscles: thelen.Muscles, excitation: Any, force: np.ndarray) -> np.ndarray:
    """One MuJoCo step of the arm with the muscles. ``force`` (float64,
    shape (4,)) holds the tendon forces at ``data.time`` on entry and those
    at ``data.time`` (now t + dt) on return, written in place.

    The sign: a muscle pulls, shortening its tendon; a gain-1 tendon
    actuator's force acts along the tendon length (positive lengthens), so
    ``ctrl = -force``. Needs an integrator that leaves ``data.ten_length``
    and ``data.ten_velocity`` at the step's start (Euler, implicit,
    implicitfast: not RK4)."""
    if model.opt.integrator == _mujoco().mjtIntegrator.mjINT_RK4:
        raise ValueError("model.opt.integrator: coupled_step needs Euler, implicit or implicitfast, not RK4")
    mujoco = _mujoco()
    np.negative(force, out=data.ctrl)
    mujoco.mj_step(model, data)  # positions and velocities at t, then the arm integrated to t + dt
    # data.ten_length / data.ten_velocity are those of t: the muscles step from t with them
    muscles.step(model.opt.timestep, excitation, data.ten_length, data.ten_velocity, out=force)
    return force


@dataclass
class ArmRun:
    """A coupled run: at each of the T = steps + 1 times ``t`` (s), the joint
    angles ``qpos`` and speeds ``qvel`` (T, 2; rad, rad/s), the tendon
    forces (T, 4; N), and the muscles' activations and fiber lengths (T, 4)."""

    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    tendon_force: np.ndarray
    activation: np.ndarray
    fiber_length: np.ndarray


def simulate_arm(excitation: Any, duration: float, *, qpos: Any = None, activation: Any = None,
                 model: Any = None, rtol: float = 1e-6) -> ArmRun:
    """The arm moved by its muscles for ``duration`` s from rest at ``qpos``
    (default ``qpos0``) under a constant ``excitation`` (in [0, 1]; one value
    or one per muscle), the muscles starting in isometric equilibrium at
    ``activation`` (default: the excitation, at least
    ``minimum_activation``). Raises ``thelen.SimulationError`` where a muscle
    leaves its domain, ValueError for a bad argument or where the arm's
    state is not finite."""
    mujoco = _mujoco()
    model = build_model() if model is None else model
    dt = model.opt.timestep
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and round(duration / dt) >= 1):
        raise ValueError(f"duration must be at least one step of {dt} s, got {duration!r}")
    steps = round(duration / dt)
    try:
        u = np.ascontiguousarray(np.broadcast_to(np.asarray(excitation, dtype=np.float64), (model.ntendon,)))
    except (TypeError, ValueError):
        raise ValueError(f"excitation: expected one number or {model.ntendon} (one per muscle), got {excitation!r}") from None
    if not np.all((u >= 0) & (u <= 1)):  # opensim4 takes any finite excitation as given; a nervous system does not
        raise ValueError(f"excitation: each must be in [0, 1], got {u.tolist()}")
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0 if qpos is None else qpos
    mujoco.mj_forward(model, data)
    if activation is None:  # at rest in activation too, down to opensim4's floor
        activation = np.maximum(u, arm_params(model).minimum_activation)
    muscles = arm_muscles(model, data.ten_length.copy(), activation, rtol=rtol)
    force = tendon_force_now(muscles, data.ten_length)
    n, nu = steps + 1, model.ntendon
    out = ArmRun(t=np.arange(n) * dt, qpos=np.empty((n, model.nq)), qvel=np.empty((n, model.nv)),
                 tendon_force=np.empty((n, nu)), activation=np.empty((n, nu)), fiber_length=np.empty((n, nu)))
    _record(out, 0, data, muscles, force)
    for k in range(1, steps + 1):
        coupled_step(model, data, muscles, u, force)
        if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
            raise ValueError(f"the arm's state is not finite at t = {data.time} s")
        _record(out, k, data, muscles, force)
    return out


def _record(run: ArmRun, k: int, data: Any, muscles: thelen.Muscles, force: np.ndarray) -> None:
    """Row k of ``run`` from the arm's and the muscles' current states."""
    run.qpos[k] = data.qpos
    run.qvel[k] = data.qvel
    run.tendon_force[k] = force
    run.activation[k] = muscles.activation
    run.fiber_length[k] = muscles.fiber_length


def prescribed_motion(model: Any, qpos_of_t: Callable[[float], Any], qvel_of_t: Callable[[float], Any],
                      t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo's tendon lengths and speeds along a prescribed joint motion (kinematics only, no dynamics):
    at each time of ``t`` the joints are set to ``qpos_of_t(t)``, ``qvel_of_t(t)``; returns (T, 4) each."""
    mujoco = _mujoco()
    data = mujoco.MjData(model)
    lengths, speeds = np.empty((t.size, model.ntendon)), np.empty((t.size, model.ntendon))
    for k, tk in enumerate(t):
        lengths[k], speeds[k] = tendon_lengths_at(model, qpos_of_t(float(tk)), qvel_of_t(float(tk)), data)
    return lengths, speeds


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: move the arm under constant excitations and print where it settles."""
    parser = argparse.ArgumentParser(prog="mujoco_arm.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--excitation", type=float, nargs=4, default=DEFAULT_EXCITATION,
                        metavar=("SF", "SE", "EF", "EE"), help="constant excitation of each muscle, in the order " + ", ".join(MUSCLE_NAMES))
    parser.add_argument("--duration", type=float, default=3.0, help="simulated time, s (default 3)")
    parser.add_argument("--rtol", type=float, default=1e-6, help="the muscles' relative tolerance (default 1e-6)")
    args = parser.parse_args(argv)
    try:
        model = build_model()
        start = time.perf_counter()
        run = simulate_arm(args.excitation, args.duration, model=model, rtol=args.rtol)
        wall = time.perf_counter() - start
    except (ImportError, ValueError, thelen.ThelenError) as e:
        print(f"mujoco_arm.py: error: {e}", file=sys.stderr)
        return 1
    steps = run.t.size - 1
    print(f"{steps} steps of {model.opt.timestep * 1e3:g} ms ({run.t[-1]:g} s simulated) in {wall:.3f} s, "
          f"{wall / steps * 1e6:.1f} us per step (MuJoCo and thelen)")
    print(f"joint angles at t = 0: shoulder {run.qpos[0, 0]:+.4f} rad, elbow {run.qpos[0, 1]:+.4f} rad")
    print(f"joint angles at the end: shoulder {run.qpos[-1, 0]:+.4f} rad, elbow {run.qpos[-1, 1]:+.4f} rad; "
          f"largest joint speed over the last 0.5 s {np.abs(run.qvel[run.t >= run.t[-1] - 0.5]).max():.2e} rad/s")
    for i, name in enumerate(MUSCLE_NAMES):
        print(f"  {name:18s} excitation {args.excitation[i]:.2f}  activation {run.activation[-1, i]:.4f}  "
              f"fiber {run.fiber_length[-1, i] * 1e3:7.2f} mm  tendon force {run.tendon_force[-1, i]:8.2f} N")
    return 0


if __name__ == "__main__":
    sys.exit(main())
