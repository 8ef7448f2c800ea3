"""Domain randomization of the physics (mujoco backend): one draw per reset from the env's
generator, applied to the episode's ``MjModel`` in place (its nominal values restored
first, so draws never accumulate).

:class:`RandomizationConfig` holds the ranges (all zero, off, by default);
``randomize="default"`` is :data:`PRESETS` ``["default"]``. What each field changes:

What each draw changes in the ``MjModel`` (the draw's name in ``info["physics_draw"]``):

* ``current`` (m/s): speed U[0, current], direction uniform on the sphere, added to the
  nominal current: ``opt.wind`` (``current`` (3,) m/s, ``current_speed``);
* ``payload`` (kg): mass U[0, payload], a dense point mass (its buoyancy neglected) at
  the tip K(n+1): the terminal link's ``body_mass``, ``body_ipos``, ``body_inertia``,
  ``body_iquat`` and ``body_gravcomp`` (scaled so that the link's buoyancy stays);
* ``density``: factor 1 + U[-density, density] of ``opt.density`` (drag) and of the
  robot's ``body_gravcomp`` (buoyancy) (``water_density`` kg/m^3);
* ``cable_stiffness``: factor s = 1 + U[-r, r] of every cable actuator's kp,
  ``actuator_gainprm[:, 0]`` and ``actuator_biasprm[:, 1]``, at the same pretension
  (``cable_stiffness`` (n,) N/m per section, ``cable_stiffness_scale``);
* ``joint_damping``: factor 1 + U[-r, r] of the universal joints' ``dof_damping``
  (``joint_damping`` (2n,) N m s/rad);
* ``frictionloss`` (N m): U[0, frictionloss] per universal joint (the nominal is 0):
  ``dof_frictionloss`` (``frictionloss`` (2n,) N m);
* ``pretension``: factor 1 + U[-r, r] of the cables' pretension (less of it: more slack
  and backlash in the pair drive): the cable actuators' ``actuator_biasprm[:, 0]``, a
  rest-length offset (``pretension`` N, section 1's straight cable; ``pretension_scale``).

The pretension and the stiffness act through the actuators' bias: a cable's tension is
``kp' (ctrl + delta - length)``, ``kp' = s kp`` and ``delta = o (1 - (1 + r) / s)``
(``o = h - rest_straight``, the nominal pretension stretch), so the commanded rest
lengths (``data.ctrl``) stay those of the nominal drive: the drawn offset is hidden from
the drive and from the slack entries of the observation, which read ``ctrl``.
Constants MuJoCo derives at compile time (``body_subtreemass``, ``*_invweight0``) keep
their nominal values.
"""

from __future__ import annotations

import weakref
from dataclasses import asdict, dataclass, fields

import mujoco
import numpy as np

from cdslm_gym.envs.config import check_ranges

__all__ = ["RandomizationConfig", "PRESETS", "as_randomization", "PhysicsRandomizer"]

# the largest value each field accepts
_HIGH = {"current": 5.0, "payload": 5.0, "density": 0.5, "cable_stiffness": 0.9,
         "joint_damping": 1.0, "frictionloss": 10.0, "pretension": 1.0}


@dataclass(frozen=True)
class RandomizationConfig:
    """Ranges of the physics' domain randomization (module docstring: what each changes).

    | field | default | "default" preset | unit | range |
    |-------|---------|------------------|------|-------|
    | current | 0 | 0.3 | m/s, largest drawn current speed | [0, 5] |
    | payload | 0 | 0.2 | kg, largest payload at the tip | [0, 5] |
    | density | 0 | 0.03 | -, half-width of the water density's relative change | [0, 0.5] |
    | cable_stiffness | 0 | 0.2 | -, half-width of the relative change | [0, 0.9] |
    | joint_damping | 0 | 0.5 | -, half-width of the relative change | [0, 1] |
    | frictionloss | 0 | 0.05 | N m, largest joint dry friction | [0, 10] |
    | pretension | 0 | 0.5 | -, half-width of the relative change | [0, 1] |
    """

    current: float = 0.0
    payload: float = 0.0
    density: float = 0.0
    cable_stiffness: float = 0.0
    joint_damping: float = 0.0
    frictionloss: float = 0.0
    pretension: float = 0.0

    def __post_init__(self):
        check_ranges(self, {name: (high, False) for name, high in _HIGH.items()},
                     prefix="RandomizationConfig.")  # every field: a range from 0

    @property
    def active(self) -> bool:
        """Any range non-zero."""
        return any(v != 0.0 for v in asdict(self).values())


#: Named ranges for ``randomize=``.
PRESETS = {"off": RandomizationConfig(),
           "default": RandomizationConfig(current=0.3, payload=0.2, density=0.03,
                                          cable_stiffness=0.2, joint_damping=0.5,
                                          frictionloss=0.05, pretension=0.5)}


def as_randomization(value) -> RandomizationConfig:
    """``randomize=``: None or False (off), True (the ``"default"`` preset), a preset's
    name (:data:`PRESETS`), a :class:`RandomizationConfig` or a dict of its fields. (The
    bools also because YAML, and so ``--env-kwargs randomize:off``, reads ``off`` as
    False.)"""
    if value is None or value is False:
        return PRESETS["off"]
    if value is True:
        return PRESETS["default"]
    if isinstance(value, RandomizationConfig):
        return value
    if isinstance(value, str):
        if value not in PRESETS:
            raise ValueError(f"randomize must be one of {sorted(PRESETS)}, a "
                             f"RandomizationConfig, a dict of its fields or None, got "
                             f"{value!r}")
        return PRESETS[value]
    if isinstance(value, dict):
        unknown = set(value) - {f.name for f in fields(RandomizationConfig)}
        if unknown:
            raise ValueError(f"randomize has unknown fields {sorted(unknown)}; allowed: "
                             f"{[f.name for f in fields(RandomizationConfig)]}")
        return RandomizationConfig(**value)
    raise TypeError(f"randomize must be a preset name, a RandomizationConfig, a dict of its "
                    f"fields, a bool or None, got {type(value).__name__}")


# the MjModel arrays a draw changes (restored to their nominal values before each draw)
_ARRAYS = ("body_mass", "body_ipos", "body_inertia", "body_iquat", "body_gravcomp",
           "actuator_gainprm", "actuator_biasprm", "dof_damping", "dof_frictionloss")


class PhysicsRandomizer:
    """Draws and applies :class:`RandomizationConfig` to a physics' models.

    Args:
        config: the ranges.
        physics: the :class:`~cdslm_gym.envs.physics.PhysicsConfig` (backend, water).

    Raises:
        ValueError: a non-zero range in the kinematic backend, or a current or density
            range without water.
    """

    def __init__(self, config: RandomizationConfig, physics):
        self.config = config
        if config.active and physics.backend != "mujoco":
            raise ValueError(f"randomize={config} needs backend='mujoco' (the kinematic "
                             f"backend has no dynamics to randomize); got backend="
                             f"{physics.backend!r}")
        if not physics.water and (config.current or config.density):
            raise ValueError(f"randomize's current and density ranges need water=True, got "
                             f"current={config.current}, density={config.density}")
        self._nominal: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    def _nominal_of(self, sim) -> dict:
        held = self._nominal.get(sim)
        if held is None:
            m = sim.model
            held = self._nominal[sim] = {
                "arrays": {name: getattr(m, name).copy() for name in _ARRAYS},
                "wind": m.opt.wind.copy(), "density": float(m.opt.density)}
        return held

    def restore(self, sim) -> None:
        """The nominal model (bitwise), where a draw changed it."""
        held = self._nominal.get(sim)
        if held is None:
            return
        m = sim.model
        for name, value in held["arrays"].items():
            getattr(m, name)[...] = value
        m.opt.wind[:] = held["wind"]
        m.opt.density = held["density"]

    def apply(self, sim, tip_body: int, rng: np.random.Generator) -> dict:
        """The nominal values restored, one draw from ``rng`` applied to ``sim.model``
        (then ``mj_forward``); returns the draw (SI, the module docstring's table)."""
        c = self.config
        nominal = self._nominal_of(sim)
        self.restore(sim)
        m, ix = sim.model, sim.index
        u = rng.uniform(-1.0, 1.0, 4)  # density, stiffness, damping, pretension factors
        direction = rng.normal(size=3)
        direction /= max(np.linalg.norm(direction), 1e-300)
        speed, payload = rng.uniform(0.0, 1.0, 2) * (c.current, c.payload)
        joints = np.asarray(ix.joint_dof)
        friction = rng.uniform(0.0, 1.0, joints.size) * c.frictionloss
        rho, s, damp, pre = 1.0 + u * (c.density, c.cable_stiffness, c.joint_damping,
                                           c.pretension)
        m.opt.wind[:] = nominal["wind"] + speed * direction
        m.opt.density = nominal["density"] * rho
        m.body_gravcomp[:] *= rho
        cables = np.asarray(ix.cable_actuators).ravel()
        kp = m.actuator_gainprm[cables, 0] * s
        offset = np.repeat(sim.robot.disc_spacing - np.asarray(ix.section_rest_straight), 4)
        m.actuator_gainprm[cables, 0] = kp
        m.actuator_biasprm[cables, 1] = -kp
        m.actuator_biasprm[cables, 0] = kp * offset * (1.0 - pre / s)
        m.dof_damping[joints] *= damp
        m.dof_frictionloss[joints] = friction
        if payload > 0.0:
            _add_point_mass(m, tip_body, m.site_pos[ix.key_sites[-1]], payload)
        mujoco.mj_forward(m, sim.data)
        return {"current": m.opt.wind.tolist(), "current_speed": float(speed),
                "payload": float(payload), "water_density": float(m.opt.density),
                "cable_stiffness": kp[::4].tolist(), "cable_stiffness_scale": float(s),
                "joint_damping": m.dof_damping[joints].tolist(),
                "frictionloss": friction.tolist(),
                "pretension": float(nominal["arrays"]["actuator_gainprm"][cables[0], 0]
                               * offset[0] * pre),
                "pretension_scale": float(pre)}


def _add_point_mass(m: mujoco.MjModel, body: int, point: np.ndarray, mass: float) -> None:
    """A point mass ``mass`` (kg) at ``point`` (body frame, m) added to ``body``: its mass,
    centre of mass, principal inertia and axes combined (parallel axis theorem), and its
    gravcomp scaled so that the body's buoyancy (gravcomp x mass x g) stays the same."""
    m0 = float(m.body_mass[body])
    c0 = m.body_ipos[body].copy()
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, m.body_iquat[body])
    rot = rot.reshape(3, 3)
    total = m0 + mass
    com = (m0 * c0 + mass * point) / total

    def shift(mu, d):
        return mu * (d @ d * np.eye(3) - np.outer(d, d))

    tensor = rot @ np.diag(m.body_inertia[body]) @ rot.T + shift(m0, c0 - com) \
        + shift(mass, point - com)
    values, axes = np.linalg.eigh(tensor)
    if np.linalg.det(axes) < 0:
        axes[:, 0] = -axes[:, 0]
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, axes.ravel())
    m.body_gravcomp[body] *= m0 / total
    m.body_mass[body] = total
    m.body_ipos[body] = com
    m.body_inertia[body] = values
    m.body_iquat[body] = quat
