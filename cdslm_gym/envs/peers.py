"""Closed-loop scripted peers of the open-loop baseline: the exact tip-following
(:class:`~cdslm_gym.envs.baseline.YardstickPolicy`'s ``"exact"``) with a correction from
what an agent could observe, scored beside it as agents are (SB3's ``predict``).

All command all 2n joints (``action_mode="full"``) at the baseline's pace: the feed
advances by ``feed_step``, halved (up to 30 times) where the reference angles would move
more than ``max_joint_step`` in one step, and every joint goes to its reference angle at
the new feed plus the peer's correction (clipped to the step; sections still in the guide
tube straight). With a zero correction a peer's action is the full-mode baseline's.

* :class:`IntegralPeer` (``"integral"``): joint-space feedback on the **measured** joint
  angles, an integral term per joint: ``I += ki (theta_ref(feed) - theta_measured)``
  every step, command ``theta_ref(feed') + I``. The measured angles are read from
  ``env.unwrapped.physics`` (the MuJoCo state, ``physics.sim.joint_angles()``); the
  whole-body observation option being added to the envs exposes the same values. ``ki``
  = 0.2 was tuned on a *training* path (``random_smooth_path(default_rng(1))``, the
  v0 defaults with the pair drive: 14.3 mm baseline tip RMSE; ki 0.1 / 0.2 / 0.3 / 0.5
  gave 10.3 / 8.8 / 9.2 / 14.0 mm) and is evaluated on the held-out suite
  (:mod:`cdslm_gym.envs.suites`).
* :class:`CompensatedPeer` (``"compensated"``): model-based static compensation. At the
  reference configuration (next feed, ``theta_ref``, at rest) MuJoCo's inverse dynamics
  on a scratch ``MjData`` (``mj_forward``: ``qfrc_bias - qfrc_gravcomp``, weight minus
  buoyancy) gives the joints' static load ``tau``; with the drive's joint stiffness
  ``K_j = 2 k r^2`` (``k`` the section's cable stiffness, the cable actuators' kp, read
  from the model: ``RobotPhysics.cable_stiffness`` for the pair and ideal drives; ``r``
  ``RobotConfig.cable_radius``) the command ``theta_ref + K^-1 tau`` lands the loaded
  joints on their reference angles. ``iterations`` > 1 refines it on the model's own
  cable statics (``theta <- theta - K^-1 net``, ``net`` the actuator, passive and bias
  forces at the reference under the command), which also takes up the pair drive's
  slack where a joint's load leans on its slack cable. Zero in the kinematic backend
  (the joints are where commanded), and with the tensioned drive's own load feed-forward
  (``drive="tensioned"``, ``feedforward=True``: the -v1 default), which already sets the
  racks so that the static load is balanced at the commanded angles: compensating again
  on top of it counted the load twice (20.5 mm pooled on the held-out suite against the
  baseline's 0.29 mm, measured before this rule).

* :class:`RetimedPeer` (``"retimed"``): open-loop, the baseline's step retimed for the
  drive: every free joint commanded ``theta_ref(feed') + lead (theta_ref(feed') -
  theta_ref(feed))``, a fraction ``lead`` of the reference's own step added (a negative
  lead: less than the step), one lead for every joint or one per section. One lead was
  swept on four *training* paths (``random_smooth_path(default_rng(k))``, k = 1..4, the
  -v1 defaults: tensioned drive, 0.16 s): tip RMSE 0.301 / 0.219 / 0.212 / 0.234 / 0.336
  mm at lead 0 / -0.05 / -0.075 / -0.1 / -0.15, and 0.57 / 0.87 mm at +0.1 / +0.2. At the
  end of a control period the tensioned drive has carried the joints past their new
  commands (the measured minus the commanded angles, projected on the step, +1.8 % and
  +2.3 % of the step on training paths 1 and 2 with the baseline), so a command short of
  the step lands nearer the reference. The default (:data:`RETIMED_LEAD`, round 2, session
  15) is a lead per section, the mean ratio to the single lead of -0.075 minimised by
  Nelder-Mead over 8 training episodes of TipFollow-v1 (random paths, reset seeds 200-207)
  and 8 of ObstacleCourse-v1 (seeds 300-307): 0.81x and 0.87x there, the proximal section
  shortened most (-0.105), the second least (-0.034). On what it was not tuned on, against
  the single lead: 0.76x on the held-out suite (0.159 against 0.208 mm, below it on 8 of
  the 9 paths), 0.82x on 20 new courses (0.180 against 0.220 mm), 1.03x on the paper's
  spiral (0.416 against 0.403 mm). Zero in the kinematic backend (the joints are where
  commanded). It reads nothing the baseline does not.

* :class:`AimedPeer` (``"aimed"``): the integral peer with the sections outside the
  guide tube re-aimed at the reference key points from the *measured* sections inside
  it. The tube holds its sections within a clearance, in which they bend under a load
  the drive does not balance (a drawn payload or current, stiffness or pretension):
  commanded straight, their measured angles reach 0.3-0.7 deg, and with the sections
  outside on their reference angles that tilt alone puts the tip 4.8 / 11.3 mm off the
  path (training paths 1 and 3 of the randomized -v1 physics, whose integral-peer tip
  RMSE is 5.2 / 11.7 mm there; the free joints' own error, 1.1 / 1.6 mm; D-H of the
  measured angles against MuJoCo's tip, 0.2 mm). Joint-space feedback cannot undo it,
  as the sections in the tube take no command. Each step the measured angles are
  smoothed, ``g += beta (theta_measured - g)`` (``g`` starts at the first measurement),
  the free sections re-aimed from ``g``'s in-tube sections at the reference key points
  at the next feed (:func:`~cdslm_gym.core.kinematics.aim_sections`), and an integral
  term on each free joint's error to the angles re-aimed at the current feed added,
  ``I += ki (theta_aimed(feed) - theta_measured)``. Unsmoothed (``beta`` = 1) the loop
  oscillates: the tilt of the tube's sections follows the load of the arm outside,
  which the re-aiming moves (5.3 mm on the nominal -v1 physics, training paths 1-4,
  without the integral term). ``ki`` = 0.2 and ``beta`` = 0.3 were chosen on training
  paths 1-4 of the randomized -v1 physics (tip RMSE, mean over the four: 3.32 mm;
  ``beta`` 0.2 / 0.5: 3.35 / 3.62; ``ki`` 0.15 / 0.3 / 0.5: 3.46 / 3.42 / 3.81; the
  integral peer 7.36). Zero in the kinematic backend (nothing bends that is not
  commanded).

* :class:`TubePeer` (``"tube"``): the integral peer that also commands the sections in
  the guide tube, for an env made with ``command_tube=True``. Where the aimed peer undoes
  their tilt downstream, this one removes it at its source: each section in the tube gets
  an integral term on its measured angles, ``I_tube += tube_ki (0 - theta_measured)``,
  commanded as its angle (the tube holds it within its clearance, in which the command
  bends it back), starting afresh when the section leaves the tube; the free joints keep
  the integral peer's term. ``ki`` = ``tube_ki`` = 0.3 were chosen on training paths 1-4
  (pooled mean tip RMSE, randomized / nominal -v1 physics): 1.87 / 0.28 mm, against
  2.10 / 0.28 at ``ki`` 0.2, 1.72 / 0.52 at ``tube_ki`` 0.4 (above 0.3 the tube's term
  oscillates on the nominal physics: 1.81 mm at 0.5 with ``ki`` 0.2), 2.17 / 0.23 at
  ``tube_ki`` 0.2; the aimed peer 3.20 / 0.33 and the integral peer 7.38 / 0.39 mm there
  (the same script). A re-aiming on top of it (the aimed peer with a tube term) did
  worse on the nominal physics (1.48 mm at ``tube_ki`` 0.2): the two loops correct the
  same tilt. With the v0 pair drive it does not help (the tube's sections sit in the
  drive's play): 13.3 mm against the integral peer's 13.4 on training paths 1-4. Zero in
  the kinematic backend (its tube holds the sections straight).

* :class:`TipPeer` (``"tip"``): the tube peer with its setpoints shifted by an integral
  of the **tip's** error. The tube peer's terms hold each joint on its reference angle;
  under a load the drive does not balance (a payload, a current, buoyancy, stiffness) the
  measured arm still differs from the D-H chain the reference assumes (the cables
  stretch, the tube's sections sit within its clearance), so the joints can be on their
  references and the tip off the path. Each step the tip's error to its foot point
  (world) is smoothed, ``e_s += beta (e - e_s)``, and the setpoint shift ``delta`` of the
  free joints moves by the damped least-squares step that carries the tip ``ki e_s``
  toward the path (the D-H Jacobian at the measured angles,
  :func:`~cdslm_gym.core.kinematics.tip_jacobian`, damping 1 mm, ``delta`` within +-2
  deg); the tube peer's integral term tracks ``theta_ref + delta`` (as
  ``residual_setpoint`` does for a learned correction). ``ki`` = 0.1 and ``beta`` = 0.1
  were chosen on sixteen training episodes of each -v1 physics (random paths of the
  1,000-path training set, reset seeds 200-215; tip RMSE over the tube peer's,
  randomized / nominal): 0.82x / 0.96x; unsmoothed (``beta`` = 1) 0.77x / 1.38x at
  ``ki`` 0.1 and 0.79x / 1.09x at 0.05 (integrating the nominal physics' lag, which
  changes sign along the path, overshoots it); ``beta`` 0.3: 0.78x / 0.99x. Zero in the
  kinematic backend (its tip is the exact solution's).
* :class:`RetimedTipPeer` (``"retimed_tip"``): the retimed peer with its commands
  shifted by the tip peer's integral of the tip's error (:class:`TipTerm`, the D-H
  Jacobian's damped least-squares step), added to the command directly: the retimed peer
  has no joint-space integral to track a setpoint, and one added (an integral on the
  joints' error, ``ki`` 0.05-0.2) made the nominal -v1 physics worse on training paths
  (0.29-0.37 mm against 0.19 on 8 episodes), the reference angles not being where the tip
  should be there. ``tip_ki`` = 0.03 and ``tip_beta`` = 1 (unsmoothed) were chosen on the
  retimed peer's own tuning episodes of the nominal -v1 physics (TipFollow-v1 random
  paths, reset seeds 200-215, and ObstacleCourse-v1, 300-307; mean tip RMSE over the
  retimed peer's, TipFollow / ObstacleCourse): 0.976 / 0.978; ``tip_ki`` 0.01 / 0.02 /
  0.04 / 0.05 / 0.1 / 0.15: 0.982 / 0.977 / 0.977 / 0.979 / 0.994 / 1.015 on TipFollow;
  ``tip_beta`` 0.5 / 0.3 (at 0.03 / 0.05): 0.980 / 0.988. Little on those episodes; on
  strongly bent paths, where the drive leaves a lasting error at large joint angles, more
  (docs/results.md). Zero in the kinematic backend (it is the retimed peer's there).

None reads the path ahead of the reference beyond what the baseline reads; all read the
env's state (feed, path, commanded angles) as the baseline does.

``PEERS`` also holds ``"mpc"`` (:class:`MPCPeer`): a model-predictive
search on the integral peer that runs its candidates ahead on the simulator's whole state.
It is a privileged ceiling (4.62 mm on the v0 held-out suite against the integral peer's
9.62) and the teacher of ``agents.distill --teacher mpc``, not one of the peers above
that a learned policy's goals compare with.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from cdslm_gym.core.kinematics import aim_sections, tip_jacobian
from cdslm_gym.core.validation import check_int, check_real
from cdslm_gym.envs.baseline import baseline_action, baseline_follower
from cdslm_gym.envs.mpc import MPCSearch, check_mpc_env
from cdslm_gym.tipfollow import TipFollower

__all__ = ["PEERS", "PeerPolicy", "IntegralPeer", "IntegralTerm", "CompensatedPeer",
           "RetimedPeer", "RetimedTerm", "AimedPeer", "AimedTerm", "AIMED_KI", "AIMED_BETA",
           "RETIMED_LEAD", "RetimedTipPeer", "RetimedTipTerm", "RETIMED_TIP_KI",
           "RETIMED_TIP_BETA", "TubePeer", "TUBE_KI", "TipPeer", "TipTerm", "TipTubeTerm",
           "TIP_KI", "TIP_BETA", "TIP_LIMIT", "make_peer", "reference_step",
           "closed_loop_action", "closed_loop_step", "held_ahead", "MPCPeer",
           "damped_tip_step", "tip_error_vector"]

#: The retimed peer's default lead, one per section from the base to the tip (tuned on
#: training episodes of TipFollow-v1 and ObstacleCourse-v1, nominal physics: the module
#: docstring). Until round 2, session 15 it was one lead, -0.075, for every joint.
RETIMED_LEAD = (-0.105, -0.034, -0.045, -0.062, -0.076, -0.078, -0.068)
#: The aimed peer's default integral gain and smoothing (chosen on training paths of the
#: randomized -v1 physics).
AIMED_KI, AIMED_BETA = 0.2, 0.3
#: The tube peer's integral gain per step, on the free joints and on the sections in the
#: guide tube alike (chosen on training paths of the -v1 physics, randomized and nominal).
TUBE_KI = 0.3
#: The tip peer's tip-space integral gain per step and its error smoothing per step
#: (chosen on training episodes of the -v1 physics, randomized and nominal), and the
#: largest setpoint shift it holds on a joint (rad).
TIP_KI, TIP_BETA, TIP_LIMIT = 0.1, 0.1, math.radians(2.0)
#: The retimed-tip peer's tip-space gain per step and its error smoothing (1: none),
#: chosen on training episodes of the nominal -v1 physics (module docstring).
RETIMED_TIP_KI, RETIMED_TIP_BETA = 0.03, 1.0


def reference_step(physics, follower: TipFollower, *,
                   feed: float | None = None) -> tuple[float, np.ndarray]:
    """The baseline's next feed (m) and the reference joint angles there ((2n,) rad):
    the feed advances by ``feed_step`` (to ``max_feed``), halved up to 30 times while the
    reference angles would move more than ``max_joint_step`` from those at the current
    feed (:func:`~cdslm_gym.envs.baseline.baseline_action` in ``action_mode="full"``,
    measured against the reference instead of the command). ``feed``: the feed to step
    from instead of ``physics.feed`` (a planner's look-ahead)."""
    act = physics.action
    feed = physics.feed if feed is None else feed
    target = min(feed + act.feed_step, physics.max_feed)
    ref_now = follower.joint_angles(feed)
    frac = 1.0
    for _ in range(30):
        f = feed + frac * (target - feed)
        ref = follower.joint_angles(f)
        if np.all(np.abs(ref - ref_now) <= act.max_joint_step + 1e-12) or frac < 1e-6:
            break
        frac *= 0.5
    return f, ref



def closed_loop_action(physics, follower: TipFollower, correction, *,
                       feed: float | None = None, q: np.ndarray | None = None) -> np.ndarray:
    """A peer's ``"full"``-mode action (float64) in the current state: the feed to the
    baseline's next feed ``f`` (:func:`reference_step`), every free joint to its
    reference angle there plus ``correction(physics, f, reference)`` ((2n,) rad; sections
    in the guide tube straight, or, where the env commands them (``command_tube``), at
    the correction's angle), each clipped to the step. A zero correction gives the
    full-mode baseline's action. ``feed`` (m) and ``q`` ((2n,) rad): a commanded state to
    act from instead of ``physics.feed`` and ``physics.q`` (a planner's look-ahead,
    :mod:`cdslm_gym.envs.mpc`)."""
    act = physics.action
    feed = physics.feed if feed is None else feed
    q = physics.q if q is None else q
    f, ref = reference_step(physics, follower, feed=feed)
    commanded = np.repeat(physics.sim.free_sections(f), 2)
    if not physics.command_limits.hold_tube:
        commanded[:] = True
    cmd = np.where(commanded, ref + correction(physics, f, ref), 0.0)
    df = f - feed
    a_feed = df / act.feed_step if act.allow_retraction else 2.0 * df / act.feed_step - 1.0
    return np.concatenate([[a_feed], np.clip((cmd - q) / act.max_joint_step, -1.0, 1.0)])

def closed_loop_step(physics, follower: TipFollower, correction) -> tuple[np.ndarray,
                                                                           np.ndarray]:
    """:func:`closed_loop_action` and the correction it added this step: ``(action,
    correction (2n,) rad)``, ``correction(physics, f, reference)`` called once (a
    closed-loop term's one update), for a planner that holds it over its look-ahead."""
    held = []

    def once(ph, f, ref):
        held.append(np.array(correction(ph, f, ref), dtype=float))
        return held[0]

    return closed_loop_action(physics, follower, once), held[0]


def held_ahead(physics, follower: TipFollower, correction: np.ndarray):
    """The look-ahead's base (:mod:`cdslm_gym.envs.mpc`) for a closed-loop base whose
    correction is ``correction`` ((2n,) rad) this step: ``ahead(feed, q)``, the
    :func:`closed_loop_action` from a look-ahead's commanded state with the correction
    held (its feedback cannot be run ahead of the measurement)."""
    def ahead(feed, q):
        return closed_loop_action(physics, follower, lambda ph, f, ref: correction,
                                  feed=feed, q=q)

    return ahead


class PeerPolicy:
    """A closed-loop scripted policy with SB3's ``predict`` for one Gymnasium env made
    with ``action_mode="full"`` (wrapped or not). Subclasses implement
    :meth:`correction`; :meth:`reset` starts an episode (called when the feed is back at
    0 or ``episode_start`` says so)."""

    name = "peer"
    #: the env arguments the peer needs (``agents.evaluate`` makes its env with them)
    env_kwargs = {"action_mode": "full"}

    def __init__(self, env):
        u = env.unwrapped
        if getattr(u, "action_mode", None) != "full":
            raise ValueError(f"peer {self.name!r} commands every joint: make its env with "
                             f"action_mode='full' (got {getattr(u, 'action_mode', None)!r})")
        for key, value in self.env_kwargs.items():
            if getattr(u, key, None) != value:
                raise ValueError(f"peer {self.name!r} needs its env made with {key}="
                                 f"{value!r} (got {getattr(u, key, None)!r})")
        self.env = u
        self._follower: tuple[int, TipFollower] | None = None

    def follower(self) -> TipFollower:
        """The exact follower of the env's current path (made once per path)."""
        physics = self.env.physics
        if self._follower is None or self._follower[0] != id(physics.path):
            self._follower = (id(physics.path), baseline_follower(physics))
        return self._follower[1]

    def reset(self) -> None:
        """Forget the last episode (nothing by default)."""

    def correction(self, physics, feed: float, reference: np.ndarray) -> np.ndarray:
        """The ``(2n,)`` rad added to ``reference`` (the angles at the next ``feed``)."""
        raise NotImplementedError

    def action(self) -> np.ndarray:
        """The action (float64) in the env's current state."""
        physics = self.env.physics
        if physics.feed == 0.0:
            self.reset()
        return closed_loop_action(physics, self.follower(), self.correction)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3's ``predict``: ``(action, state)``, the action float64 (as the baseline's)."""
        if episode_start is not None and np.any(episode_start):
            self.reset()
        return self.action(), state


class IntegralTerm:
    """The integral peer's correction, its one home (also the base of
    ``action_mode="residual_full", residual_base="integral"``): ``I += ki (theta_ref(feed)
    - theta_measured)`` each call, zero on the sections still in the guide tube at the
    next feed. With ``tube_ki`` > 0 (the tube peer) the sections in the tube get a term
    of their own, ``I_tube += tube_ki (0 - theta_measured)``, that commands them back to
    straight; a section's term starts afresh when it leaves the tube.

    Args:
        n_joints: 2n.
        ki: integral gain per step, in [0, 2].
        follower: a callable returning the exact follower of the current path.
        tube_ki: the tube sections' integral gain per step, in [0, 2] (0: none).
    """

    def __init__(self, n_joints: int, ki: float, follower, tube_ki: float = 0.0):
        self.ki = check_real("ki", ki, low=0.0, high=2.0)
        self.tube_ki = check_real("tube_ki", tube_ki, low=0.0, high=2.0)
        self.integral = np.zeros(int(n_joints))
        self.tube_integral = np.zeros(int(n_joints))
        self._follower = follower

    def reset(self) -> None:
        self.integral[:] = 0.0
        self.tube_integral[:] = 0.0

    def __call__(self, physics, feed: float, reference: np.ndarray,
                 offset: np.ndarray | None = None) -> np.ndarray:
        """The term after this step's update. ``offset`` ((2n,) rad, or None): a shift of
        every joint's setpoint (``residual_setpoint``): the free joints integrate
        ``theta_ref + offset - theta_measured``, the sections in the tube
        ``offset - theta_measured``."""
        # the error at the current feed: the reference there minus the measured angles
        measured = physics.sim.joint_angles()
        error = self._follower().joint_angles(physics.feed) - measured
        if offset is not None:
            error = error + offset
        self.integral += self.ki * error
        free_next = np.repeat(physics.sim.free_sections(feed), 2)
        self.integral[~free_next] = 0.0
        if self.tube_ki == 0.0:
            return self.integral
        in_tube = ~np.repeat(physics.sim.free_sections(physics.feed), 2)
        target = measured if offset is None else measured - offset
        self.tube_integral -= self.tube_ki * np.where(in_tube, target, 0.0)
        self.tube_integral[free_next] = 0.0
        return self.integral + self.tube_integral


class IntegralPeer(PeerPolicy):
    """The exact baseline with an integral term on each joint's measured error (module
    docstring, :class:`IntegralTerm`). ``ki``: integral gain per step, in [0, 2]; default
    0.2 (tuned on a training path)."""

    name = "integral"

    def __init__(self, env, *, ki: float = 0.2):
        super().__init__(env)
        self.term = IntegralTerm(self.env.robot.n_joints, ki, self.follower)

    @property
    def ki(self) -> float:
        return self.term.ki

    @property
    def integral(self) -> np.ndarray:
        return self.term.integral

    def reset(self) -> None:
        self.term.reset()

    def correction(self, physics, feed: float, reference: np.ndarray) -> np.ndarray:
        return self.term(physics, feed, reference)


class TubePeer(IntegralPeer):
    """The integral peer with the sections in the guide tube held straight by feedback
    (module docstring, :class:`IntegralTerm` with ``tube_ki``); its env must command them
    (``command_tube=True``). ``ki``: the free joints' integral gain per step;
    ``tube_ki``: the tube sections'; both in [0, 2], default :data:`TUBE_KI`."""

    name = "tube"
    env_kwargs = {"action_mode": "full", "command_tube": True}

    def __init__(self, env, *, ki: float = TUBE_KI, tube_ki: float = TUBE_KI):
        PeerPolicy.__init__(self, env)
        self.term = IntegralTerm(self.env.robot.n_joints, ki, self.follower, tube_ki)


def tip_error_vector(physics) -> np.ndarray:
    """The tip's error to its foot point on the path, ``(3,)`` m in the world frame (the
    vector whose length is ``info["tip_error"]``), in the current state."""
    m = physics.metrics
    return physics.path.point_at(m.foot_arc) - m.key_points[-1]


def damped_tip_step(physics, robot, error, damping: float) -> np.ndarray:
    """The damped least-squares joint step ``J^T (J J^T + damping^2 I)^-1 error`` ((2n,)
    rad) that carries the tip by ``error`` ((3,) m) to first order, ``J`` the D-H tip
    Jacobian (:func:`~cdslm_gym.core.kinematics.tip_jacobian`) at the measured angles and
    feed with the columns of the sections in the guide tube zeroed (``damping`` m)."""
    sim = physics.sim
    free = np.repeat(sim.free_sections(physics.feed), 2)
    jac = tip_jacobian(sim.joint_angles(), robot, feed=physics.feed) * free
    return jac.T @ np.linalg.solve(jac @ jac.T + damping ** 2 * np.eye(3), error)


class TipTerm:
    """The tip peer's setpoint shift, its one home (module docstring): each call the tip's
    error to its foot point on the path (world, m) is smoothed, ``e_s += beta (e - e_s)``
    (``e_s`` starts at the first error), and the shift moves by the damped least-squares
    step that would carry the tip by ``ki e_s`` over the free joints,
    ``delta += ki J^T (J J^T + damping^2 I)^-1 e_s``, ``J`` the D-H tip Jacobian
    (:func:`~cdslm_gym.core.kinematics.tip_jacobian`) at the measured angles and feed with
    the columns of the sections in the guide tube zeroed; then zeroed on the sections in
    the tube and held within ``+-limit`` rad.

    Args:
        robot: the arm.
        ki: gain per step, in [0, 2].
        beta: the error's smoothing per step, in (0, 1] (1: none).
        limit: the largest shift of a joint, rad, in (0, 1].
        damping: m, in (0, 1].
    """

    def __init__(self, robot, ki: float, beta: float, limit: float = TIP_LIMIT,
                 damping: float = 1e-3):
        self.robot = robot
        self.ki = check_real("ki", ki, low=0.0, high=2.0)
        self.beta = check_real("beta", beta, low=0.0, high=1.0, low_open=True)
        self.limit = check_real("limit", limit, low=0.0, high=1.0, low_open=True)
        self.damping = check_real("damping", damping, low=0.0, high=1.0, low_open=True)
        self.offset = np.zeros(robot.n_joints)
        self.smoothed: np.ndarray | None = None

    def reset(self) -> None:
        self.offset[:] = 0.0
        self.smoothed = None

    def __call__(self, physics, feed: float) -> np.ndarray | None:
        """The shift after this step's update ((2n,) rad), or None where it is zero (always
        in the kinematic backend, whose tip is the exact solution's, within 1e-10 m)."""
        if physics.backend != "mujoco":
            return None
        error = tip_error_vector(physics)
        if self.smoothed is None:
            self.smoothed = error
        else:
            self.smoothed = self.smoothed + self.beta * (error - self.smoothed)
        self.offset += self.ki * damped_tip_step(physics, self.robot, self.smoothed,
                                                 self.damping)
        self.offset[~np.repeat(physics.sim.free_sections(feed), 2)] = 0.0
        np.clip(self.offset, -self.limit, self.limit, out=self.offset)
        return self.offset if np.any(self.offset) else None


class TipTubeTerm(IntegralTerm):
    """The tip peer's correction, its one home (also the base of
    ``action_mode="residual_full", residual_base="tip"``): the tube peer's
    :class:`IntegralTerm` tracking the setpoints shifted by the :class:`TipTerm`
    ``delta``, plus ``delta``. With ``offset`` (``residual_setpoint``) the term tracks
    ``theta_ref + delta + offset`` and the caller adds ``offset`` to the command, as for
    the integral and tube bases.

    Args:
        robot: the arm.
        follower: a callable returning the exact follower of the current path.
        ki, tube_ki: the tube peer's gains (:class:`IntegralTerm`).
        tip_ki, tip_beta: the tip term's gain and smoothing (:class:`TipTerm`).
    """

    def __init__(self, robot, follower, *, ki: float = TUBE_KI, tube_ki: float = TUBE_KI,
                 tip_ki: float = TIP_KI, tip_beta: float = TIP_BETA):
        super().__init__(robot.n_joints, ki, follower, tube_ki)
        self.tip = TipTerm(robot, tip_ki, tip_beta)

    def reset(self) -> None:
        super().reset()
        self.tip.reset()

    def __call__(self, physics, feed: float, reference: np.ndarray,
                 offset: np.ndarray | None = None) -> np.ndarray:
        shift = self.tip(physics, feed)
        if shift is None:
            return super().__call__(physics, feed, reference, offset)
        total = shift if offset is None else shift + offset
        return super().__call__(physics, feed, reference, total) + shift


class TipPeer(TubePeer):
    """The tube peer with its setpoints shifted by an integral of the tip's error in the
    world (module docstring, :class:`TipTubeTerm`): it commands ``theta_ref + delta + I``,
    ``I`` the tube peer's integral term tracking ``theta_ref + delta``. ``ki``,
    ``tube_ki``: the tube peer's gains; ``tip_ki``, ``tip_beta``: the tip term's gain and
    smoothing, default :data:`TIP_KI`, :data:`TIP_BETA`."""

    name = "tip"

    def __init__(self, env, *, ki: float = TUBE_KI, tube_ki: float = TUBE_KI,
                 tip_ki: float = TIP_KI, tip_beta: float = TIP_BETA):
        PeerPolicy.__init__(self, env)
        self.term = TipTubeTerm(self.env.robot, self.follower, ki=ki, tube_ki=tube_ki,
                                tip_ki=tip_ki, tip_beta=tip_beta)


class CompensatedPeer(PeerPolicy):
    """The exact baseline commanded ``theta_ref + K^-1 tau`` (module docstring).
    ``iterations``: refinements on the model's cable statics, 1..50 (1: the formula
    alone); default 8."""

    name = "compensated"

    def __init__(self, env, *, iterations: int = 8):
        super().__init__(env)
        self.iterations = check_int("iterations", iterations, low=1, high=50)
        self._scratch: dict = {}  # per model: (MjData, (2n,) 1/K)

    def _model_parts(self, sim):
        held = self._scratch.get(id(sim.model))
        if held is None or held[0] is not sim.model:
            r = self.env.robot.cable_radius
            k = np.repeat(np.asarray(sim.index.section_stiffness, dtype=float), 2)
            held = self._scratch[id(sim.model)] = (sim.model, mujoco.MjData(sim.model),
                                                   1.0 / (2.0 * k * r * r))
        return held[1], held[2]

    def correction(self, physics, feed: float, reference: np.ndarray) -> np.ndarray:
        sim = physics.sim if physics.backend == "mujoco" else None
        if sim is None or (sim.physics.drive == "tensioned" and sim.physics.feedforward):
            return np.zeros_like(reference)  # nothing left to compensate (module docstring)
        from cdslm_gym.sim import joints_to_ctrl

        model, ix, robot = sim.model, sim.index, self.env.robot
        data, k_inv = self._model_parts(sim)
        dof, free = ix.joint_dof, np.repeat(sim.free_sections(feed), 2)
        data.qpos[:] = sim.data.qpos
        data.qpos[ix.feed_qpos] = feed
        data.qpos[ix.joint_qpos] = reference
        data.qvel[:] = 0.0
        cmd = reference.copy()
        lim = robot.joint_limit
        for _ in range(self.iterations):  # theta <- theta - K^-1 net, at rest at the reference
            joints_to_ctrl(model, np.clip(np.where(free, cmd, 0.0), -lim, lim), feed,
                           robot=robot, index=ix, chain=physics.config.command_chain,
                           out=data.ctrl)
            mujoco.mj_forward(model, data)
            net = data.qfrc_actuator[dof] + data.qfrc_passive[dof] - data.qfrc_bias[dof]
            cmd = cmd - np.where(free, net, 0.0) * k_inv
        return cmd - reference


class RetimedTerm:
    """The retimed peer's correction, its one home (also the base of
    ``action_mode="residual_full", residual_base="retimed"``): ``lead (theta_ref(feed') -
    theta_ref(feed))`` on the free joints; zero in the kinematic backend.

    Args:
        lead: the fraction of the reference's step added, each in [-1, 1]: one number for
            every joint, or one per section (``n_sections`` numbers from the base to the
            tip; both joints of a section take its lead).
        follower: a callable returning the exact follower of the current path.
        n_sections: the arm's sections, which a per-section ``lead`` must number.
    """

    def __init__(self, lead, follower, n_sections: int):
        if np.ndim(lead) == 0:
            self.lead = check_real("lead", lead, low=-1.0, high=1.0)
            self._joint_lead = self.lead
        else:
            if np.ndim(lead) != 1 or len(lead) != n_sections:
                raise ValueError(f"lead must be a number or {n_sections} numbers (one per "
                                 f"section), got shape {np.shape(lead)}")
            self.lead = tuple(check_real(f"lead[{k}]", v, low=-1.0, high=1.0)
                              for k, v in enumerate(lead))
            self._joint_lead = np.repeat(np.array(self.lead), 2)
        self._follower = follower

    def reset(self) -> None:
        """Nothing to forget (open loop)."""

    def __call__(self, physics, feed: float, reference: np.ndarray) -> np.ndarray:
        if physics.backend != "mujoco":
            return np.zeros_like(reference)  # the joints are where commanded
        step = reference - self._follower().joint_angles(physics.feed)
        return np.where(np.repeat(physics.sim.free_sections(feed), 2),
                        self._joint_lead * step, 0.0)


class RetimedPeer(PeerPolicy):
    """The exact baseline's step retimed for the drive (module docstring,
    :class:`RetimedTerm`): each free joint commanded ``theta_ref(feed') + lead
    (theta_ref(feed') - theta_ref(feed))``. ``lead``: the fraction of the reference's
    step added, in [-1, 1], one number or one per section; default :data:`RETIMED_LEAD`
    (tuned on training episodes of the -v1 physics)."""

    name = "retimed"

    def __init__(self, env, *, lead=RETIMED_LEAD):
        super().__init__(env)
        self.term = RetimedTerm(lead, self.follower, self.env.robot.n_sections)

    @property
    def lead(self) -> float | tuple[float, ...]:
        return self.term.lead

    def correction(self, physics, feed: float, reference: np.ndarray) -> np.ndarray:
        return self.term(physics, feed, reference)


class RetimedTipTerm:
    """The retimed-tip peer's correction, its one home (also the base of
    ``action_mode="residual_full", residual_base="retimed_tip"``): the retimed peer's
    lead (:class:`RetimedTerm`) plus the :class:`TipTerm`'s setpoint shift, added to the
    command directly (no joint-space integral term tracks it, as the retimed peer has
    none); zero in the kinematic backend.

    Args:
        robot: the arm.
        follower: a callable returning the exact follower of the current path.
        lead: the retimed term's lead (:class:`RetimedTerm`).
        tip_ki, tip_beta: the tip term's gain and smoothing (:class:`TipTerm`).
    """

    def __init__(self, robot, follower, *, lead=RETIMED_LEAD, tip_ki: float = RETIMED_TIP_KI,
                 tip_beta: float = RETIMED_TIP_BETA):
        self.retimed = RetimedTerm(lead, follower, robot.n_sections)
        self.tip = TipTerm(robot, tip_ki, tip_beta)

    def reset(self) -> None:
        self.tip.reset()

    def __call__(self, physics, feed: float, reference: np.ndarray) -> np.ndarray:
        lead = self.retimed(physics, feed, reference)
        shift = self.tip(physics, feed)
        return lead if shift is None else lead + shift


class RetimedTipPeer(PeerPolicy):
    """The retimed peer with its commands shifted by an integral of the tip's error in
    the world (module docstring, :class:`RetimedTipTerm`). ``lead``: the retimed term's
    (default :data:`RETIMED_LEAD`); ``tip_ki``, ``tip_beta``: the tip term's gain and
    smoothing, default :data:`RETIMED_TIP_KI`, :data:`RETIMED_TIP_BETA`."""

    name = "retimed_tip"

    def __init__(self, env, *, lead=RETIMED_LEAD, tip_ki: float = RETIMED_TIP_KI,
                 tip_beta: float = RETIMED_TIP_BETA):
        super().__init__(env)
        self.term = RetimedTipTerm(self.env.robot, self.follower, lead=lead, tip_ki=tip_ki,
                                   tip_beta=tip_beta)

    def reset(self) -> None:
        self.term.reset()

    def correction(self, physics, feed: float, reference: np.ndarray) -> np.ndarray:
        return self.term(physics, feed, reference)


class AimedTerm:
    """The aimed peer's correction, its one home (also the base of
    ``action_mode="residual_full", residual_base="aimed"``; module docstring): the free
    sections re-aimed at the reference key points at the next feed from the smoothed
    measured angles of the sections in the guide tube, plus an integral term on each free
    joint's error to its angle re-aimed at the current feed; zero on the sections in the
    tube at the next feed, and in the kinematic backend.

    Args:
        robot: the arm.
        ki: integral gain per step, in [0, 2].
        beta: the measured angles' smoothing per step, in (0, 1] (1: none).
        follower: a callable returning the exact follower of the current path.
    """

    def __init__(self, robot, ki: float, beta: float, follower):
        self.robot = robot
        self.ki = check_real("ki", ki, low=0.0, high=2.0)
        self.beta = check_real("beta", beta, low=0.0, high=1.0, low_open=True)
        self.integral = np.zeros(robot.n_joints)
        self.smoothed: np.ndarray | None = None
        self._follower = follower

    def reset(self) -> None:
        self.integral[:] = 0.0
        self.smoothed = None

    def _aimed(self, feed: float, free: np.ndarray) -> np.ndarray:
        first = self.robot.n_sections - int(np.count_nonzero(free))
        return aim_sections(self._follower().key_points(feed), self.smoothed, first,
                            self.robot, feed=feed)

    def __call__(self, physics, feed: float, reference: np.ndarray) -> np.ndarray:
        if physics.backend != "mujoco":
            return np.zeros_like(reference)  # nothing bends that is not commanded
        sim = physics.sim
        measured = sim.joint_angles()
        if self.smoothed is None:
            self.smoothed = measured.copy()
        else:
            self.smoothed += self.beta * (measured - self.smoothed)
        free_now, free_next = sim.free_sections(physics.feed), sim.free_sections(feed)
        joints_now, joints_next = np.repeat(free_now, 2), np.repeat(free_next, 2)
        error = self._aimed(physics.feed, free_now) - measured
        self.integral += self.ki * np.where(joints_now, error, 0.0)
        self.integral[~joints_next] = 0.0
        aimed = self._aimed(feed, free_next)
        return np.where(joints_next, aimed - reference + self.integral, 0.0)


class AimedPeer(PeerPolicy):
    """The integral peer with the free sections re-aimed from the measured sections in
    the guide tube (module docstring, :class:`AimedTerm`). ``ki``: integral gain per
    step, in [0, 2], default 0.2; ``beta``: the measured angles' smoothing, in (0, 1],
    default 0.3 (both chosen on training paths)."""

    name = "aimed"

    def __init__(self, env, *, ki: float = AIMED_KI, beta: float = AIMED_BETA):
        super().__init__(env)
        self.term = AimedTerm(self.env.robot, ki, beta, self.follower)

    def reset(self) -> None:
        self.term.reset()

    def correction(self, physics, feed: float, reference: np.ndarray) -> np.ndarray:
        return self.term(physics, feed, reference)



class MPCPeer(PeerPolicy):
    """:class:`~cdslm_gym.envs.mpc.MPCSearch` as a peer, for an env made with
    ``action_mode="full"`` and the mujoco backend: the action is the base's plus the
    search's correction. Privileged (:mod:`cdslm_gym.envs.mpc`): not a peer of the learned
    policies' goals.

    Args:
        env: the env.
        base: ``"integral"`` (default: the integral peer, :class:`IntegralPeer`, gain
            ``ki``; the look-ahead holds its term) or ``"exact"`` (the open-loop baseline,
            :func:`~cdslm_gym.envs.baseline.baseline_action`).
        ki: the integral base's gain per step, in [0, 2].
        **search: :class:`~cdslm_gym.envs.mpc.MPCSearch`'s keyword arguments.
    """

    name = "mpc"

    def __init__(self, env, *, base: str = "integral", ki: float = 0.2, **search):
        super().__init__(env)
        if base not in ("exact", "integral"):
            raise ValueError(f"base must be 'exact' or 'integral', got {base!r}")
        check_mpc_env(self.env)
        self.base = base
        self.search = MPCSearch(**search)
        self.term = (IntegralTerm(self.env.robot.n_joints, ki, self.follower)
                     if base == "integral" else None)

    def reset(self) -> None:
        self.search.reset()
        if self.term is not None:
            self.term.reset()

    def action(self) -> np.ndarray:
        """The action (float64) in the env's current state."""
        physics = self.env.physics
        if physics.feed == 0.0:
            self.reset()
        follower = self.follower()
        if self.term is None:
            base, ahead = baseline_action(physics, follower), None
        else:
            base, corr = closed_loop_step(physics, follower, self.term)
            ahead = held_ahead(physics, follower, corr)
        out = base.copy()
        out[1:] += self.search.correction(physics, follower, base, ahead)
        return np.clip(out, -1.0, 1.0)


#: The peers by name (``agents.evaluate --model peer:<name>``).
#: ``"mpc"`` (:class:`MPCPeer`) plans on the simulator's whole state:
#: a privileged ceiling, not among the peers a learned policy's goals compare with.
PEERS = {"integral": IntegralPeer, "compensated": CompensatedPeer, "retimed": RetimedPeer,
         "aimed": AimedPeer, "tube": TubePeer, "tip": TipPeer, "retimed_tip": RetimedTipPeer,
         "mpc": MPCPeer}


def make_peer(name: str, env, **kwargs) -> PeerPolicy:
    """The peer ``name`` (a key of :data:`PEERS`) for ``env`` (``action_mode="full"``)."""
    if name not in PEERS:
        raise ValueError(f"peer must be one of {sorted(PEERS)}, got {name!r}")
    return PEERS[name](env, **kwargs)
