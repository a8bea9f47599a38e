"""``GraspEnv``: the grasp-and-lift task as a gymnasium environment on the project's :class:`Simulator`
(docs/imitation.md).

Built like sim_node (``load_scene`` + ``HandModel(hand_yaml, scene)``); one step holds the action's joint targets
for ``1 / control_hz`` s of physics, as sim_node holds the latest /hand_model/actions between ticks. The
initial state of an episode is a demonstration's (``initial_states``, the /sim/state layout: full physics state
then ctrl) with probability ``1 - eps``, else a randomised one; ``sigma`` adds uniform noise of that standard
deviation to it (the paper's Fig. 6 test). Success is
:func:`hand_retarget_ros.episodes.metrics.episode_metrics`'s, reported
in ``info`` when the episode ends; the reward (the object's lift in m) is for evaluation only.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import gymnasium as gym
import mujoco
import numpy as np

from gail_policy.observation import ObservationConfig, Observer
from hand_retarget_ros.config import DEFAULT_HAND, DEFAULT_SCENE, load_scene
from hand_retarget_ros.episodes.metrics import MetricsConfig, episode_metrics
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.sim import STATE_QPOS, Simulator

GLOBAL_ACTIONS = ("relative", "absolute")
# what a snapshot keeps of the simulation: everything mj_step reads, the constraint solver's warm start included
# (without it a restored step differs by round-off, and a grasp's contacts amplify that)
SNAPSHOT_STATE = mujoco.mjtState.mjSTATE_INTEGRATION | mujoco.mjtState.mjSTATE_WARMSTART
RESET_OPTIONS = ("sigma", "eps", "initial_state", "demo")


@dataclass
class GraspEnvConfig:
    hand: str = DEFAULT_HAND  # hand-mapping YAML (as sim_node's hand_yaml)
    scene: str = DEFAULT_SCENE  # scene YAML (as sim_node's scene_yaml)
    control_hz: float = 30.0  # one env step = this rate's period of physics with the action held
    max_steps: int = 150  # episode length (5 s at 30 Hz: the synthetic demonstrations' length)
    global_action: str = "relative"  # base DoFs: "relative" (change of the previous target) or "absolute"
    max_base_step: tuple[float, float] = (0.04, 0.2)  # relative: |action| = 1 moves a slide / hinge target this much
    eps: float = 0.0  # probability of a randomised initial state instead of a demonstration's
    sigma: float = 0.0  # std of the uniform noise added to the initial state (m / rad)
    object_jitter: float = 0.03  # randomised start: object x, y uniform within +- this (m)
    hand_jitter: float = 0.03  # randomised start: hand base slides uniform within +- this (m) around neutral
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)


class ActionCodec:
    """Normalised actions in [-1, 1] <-> the hand's joint targets (docs/imitation.md, "Actions").

    Finger targets are absolute: ``target = lower + (a + 1) / 2 (upper - lower)``. Base targets are the same with
    ``global_action="absolute"``; with ``"relative"`` they are ``previous target + a * max_base_step`` (slides in m,
    hinges in rad), the authors' choice."""

    def __init__(self, hand: HandModel, global_action: str = "relative", max_base_step=(0.04, 0.2)):
        if global_action not in GLOBAL_ACTIONS:
            raise ValueError(f"global_action must be one of {GLOBAL_ACTIONS}, got {global_action!r}")
        self.hand = hand
        self.relative = hand.is_base & (global_action == "relative")
        hinge = np.array([hand.model.jnt_type[j] == 3 for j in hand.act_joint_ids])  # mjJNT_HINGE
        self.step = np.where(hinge, max_base_step[1], max_base_step[0])
        self.lower, self.upper = hand.lower, hand.upper

    def decode(self, action: np.ndarray, previous: np.ndarray) -> np.ndarray:
        a = np.clip(np.asarray(action, float), -1.0, 1.0)
        absolute = self.lower + (a + 1.0) * 0.5 * (self.upper - self.lower)
        # +-1 give the limits exactly: a target a round-off inside a joint limit moves the limit constraint
        absolute = np.where(a <= -1.0, self.lower, np.where(a >= 1.0, self.upper, absolute))
        return self.hand.clip(np.where(self.relative, previous + a * self.step, absolute))

    def encode(self, targets: np.ndarray, previous: np.ndarray) -> np.ndarray:
        """The action that :meth:`decode` turns into ``targets`` (clipped to [-1, 1]) from ``previous``."""
        t = np.asarray(targets, float)
        absolute = 2.0 * (t - self.lower) / (self.upper - self.lower) - 1.0
        return np.clip(np.where(self.relative, (t - previous) / self.step, absolute), -1.0, 1.0)

    def encode_sequence(self, targets: np.ndarray, initial_ctrl: np.ndarray) -> np.ndarray:
        """Actions (T, n_act) of a target sequence (T, n_act) that starts from ``initial_ctrl``."""
        prev = np.vstack([initial_ctrl[None], targets[:-1]])
        return np.stack([self.encode(t, p) for t, p in zip(targets, prev)])


class GraspEnv(gym.Env):
    """Grasp and lift the scene's object (observation: :class:`~gail_policy.observation.Observer`)."""

    metadata = {"render_modes": []}

    def __init__(self, config: GraspEnvConfig | None = None, initial_states: np.ndarray | None = None, **overrides):
        known = {f.name for f in fields(GraspEnvConfig)}
        bad = sorted(set(overrides) - known)
        if bad:
            raise ValueError(f"GraspEnv: unknown option(s) {', '.join(bad)}; valid: {', '.join(sorted(known))}")
        if isinstance(overrides.get("observation"), dict):  # from a dataset's / checkpoint's JSON env_kwargs
            overrides["observation"] = ObservationConfig(**overrides["observation"])
        cfg = replace(config or GraspEnvConfig(), **overrides)
        if not cfg.control_hz > 0 or cfg.max_steps < 1:
            raise ValueError(
                f"GraspEnv: control_hz must be > 0 and max_steps >= 1, got {cfg.control_hz}, {cfg.max_steps}"
            )
        check_probability_sigma(cfg.eps, cfg.sigma)
        self.config = cfg
        scene = load_scene(cfg.scene).scene
        self.hand = HandModel(cfg.hand, scene)
        self.sim = Simulator(self.hand)
        self.codec = ActionCodec(self.hand, cfg.global_action, cfg.max_base_step)
        self.observer = Observer(self.hand, cfg.observation)
        self.state_size = self.sim.nstate + self.hand.n_act
        self.initial_states = self._check_states(initial_states)
        self.init_object_pos = scene.object_pos().copy()
        self.init_object_quat = np.asarray(scene.object.quat, float)
        n = self.observer.size
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self.hand.n_act,), np.float64)  # float32 would cost 1e-8 rad
        self.dt = 1.0 / cfg.control_hz
        self.target = self.hand.neutral_actions.copy()
        self.steps = 0
        self.object_z: list[float] = []
        self.contact: list[np.ndarray] = []
        self.rest_z = 0.0
        self.initial_state = np.zeros(self.state_size)

    def _check_states(self, states) -> np.ndarray:
        if states is None:
            return np.zeros((0, self.state_size))
        s = np.asarray(states, float)
        if s.ndim == 1:
            s = s[None]
        if s.ndim != 2 or s.shape[1] != self.state_size:
            raise ValueError(
                f"GraspEnv: initial states must have {self.state_size} values each (state({self.sim.nstate}),"
                f"ctrl({self.hand.n_act}) as /sim/state), got shape {s.shape}"
            )
        return s

    # --- initial states -------------------------------------------------------------------------
    def random_state(self) -> np.ndarray:
        """A randomised start: object shifted on the table, neutral hand with its base shifted (above it)."""
        rng, cfg, h = self.np_random, self.config, self.hand
        pos = self.init_object_pos.copy()
        pos[:2] += rng.uniform(-cfg.object_jitter, cfg.object_jitter, 2)
        shift = {"base_x": pos[0] - self.init_object_pos[0], "base_y": pos[1] - self.init_object_pos[1], "base_z": 0.0}
        a = h.neutral_actions.copy()
        for name, offset in shift.items():
            if name in h.base_idx:  # the base slides are world-aligned (HandModel's add_base)
                a[h.base_idx[name]] += offset + rng.uniform(-cfg.hand_jitter, cfg.hand_jitter)
        self.sim.reset(pos, self.init_object_quat, actions=h.clip(a))
        return self.sim.full_state()

    def perturb(self, state: np.ndarray, sigma: float) -> np.ndarray:
        """``state`` with uniform noise of std ``sigma`` (half-width sigma sqrt 3) on the hand's actuated joints
        (qpos and their ctrl alike: the hand starts at rest at its target) and the object's x, y."""
        if sigma <= 0:
            return state
        h, s = self.hand, state.copy()
        half = sigma * np.sqrt(3.0)
        noise = self.np_random.uniform(-half, half, h.n_act)
        q0 = STATE_QPOS
        s[q0 + h.act_qposadr] = np.clip(s[q0 + h.act_qposadr] + noise, h.lower, h.upper)
        s[self.sim.nstate :] = h.clip(s[self.sim.nstate :] + noise)
        s[q0 + h.object_qposadr : q0 + h.object_qposadr + 2] += self.np_random.uniform(-half, half, 2)
        return s

    # --- gymnasium API --------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        opts = dict(options or {})
        bad = sorted(set(opts) - set(RESET_OPTIONS))
        if bad:
            raise ValueError(f"GraspEnv.reset: unknown option(s) {', '.join(bad)}; valid: {', '.join(RESET_OPTIONS)}")
        eps, sigma = float(opts.get("eps", self.config.eps)), float(opts.get("sigma", self.config.sigma))
        check_probability_sigma(eps, sigma)
        source = "random"
        if opts.get("initial_state") is not None:
            state, source = self._check_states(opts["initial_state"])[0], "given"
        elif opts.get("demo") is not None:
            i = int(opts["demo"])
            if not 0 <= i < len(self.initial_states):
                raise ValueError(f"GraspEnv.reset: demo {i} out of range ({len(self.initial_states)} initial states)")
            state, source = self.initial_states[i], f"demo {i}"
        elif len(self.initial_states) and self.np_random.random() >= eps:
            i = int(self.np_random.integers(len(self.initial_states)))
            state, source = self.initial_states[i], f"demo {i}"
        else:
            state = self.random_state()
        state = self.perturb(np.asarray(state, float), sigma)
        self.initial_state = state
        self.set_full_state(state)
        self.rest_z = float(self.sim.object_pose()[0][2])
        self.steps = 0
        self.object_z, self.contact = [], []
        return self.observer(self.sim.data), {"start": source, "sigma": sigma}

    def snapshot(self) -> dict:
        """The episode so far, for :meth:`restore` to continue it bit for bit (a resumed training run): the
        simulation (:data:`SNAPSHOT_STATE`), the targets, the step count, the episode's records and the random
        generator.  Numpy arrays and Python scalars only."""
        return {
            "sim": self.sim.get_state(SNAPSHOT_STATE),
            "target": self.target.copy(),
            "steps": self.steps,
            "object_z": np.asarray(self.object_z, float),
            "contact": np.asarray(self.contact, float).reshape(-1, 6),
            "rest_z": self.rest_z,
            "initial_state": self.initial_state.copy(),
            "rng": self.np_random.bit_generator.state,
        }

    def restore(self, snap: dict) -> None:
        """Continue the episode a :meth:`snapshot` of an environment of the same configuration describes."""
        sim, size = np.asarray(snap["sim"], float), mujoco.mj_stateSize(self.sim.model, SNAPSHOT_STATE)
        if sim.shape != (size,):
            raise ValueError(f"GraspEnv.restore: a snapshot of {sim.size} values, this model's has {size}")
        self.sim.set_state(sim, SNAPSHOT_STATE)
        self.target = np.asarray(snap["target"], float).copy()
        self.steps = int(snap["steps"])
        self.object_z = [float(z) for z in np.asarray(snap["object_z"], float)]
        self.contact = [c.copy() for c in np.asarray(snap["contact"], float)]
        self.rest_z = float(snap["rest_z"])
        self.initial_state = np.asarray(snap["initial_state"], float).copy()
        self.np_random.bit_generator.state = snap["rng"]

    def set_full_state(self, state: np.ndarray) -> None:
        """Restore a /sim/state vector (physics state, then ctrl); the base's previous target is the ctrl."""
        self.target = self.sim.set_full_state(state)

    def step(self, action):
        self.target = self.codec.decode(action, self.target)
        self.sim.apply(self.target)
        stable = self.sim.step(self.dt)
        self.steps += 1
        z = float(self.sim.object_pose()[0][2])
        self.object_z.append(z)
        self.contact.append(self.sim.contact_distances())
        obs = self.observer(self.sim.data)
        lift = z - self.rest_z
        info = {"lift": lift}
        terminated = not stable
        truncated = self.steps >= self.config.max_steps
        if terminated or truncated:
            m = episode_metrics(np.array(self.object_z), self.rest_z, np.array(self.contact), self.config.metrics)
            info.update(success=m["success"], metrics=m, unstable=not stable)
        return obs, float(max(lift, 0.0)), terminated, truncated, info


def control_period(rate_hz: float, physics_dt: float) -> float:
    """Simulated seconds of one control step: whole physics steps, as ``Simulator.step(1 / rate_hz)`` rounds them
    (``GraspEnv.step`` holds each action this long; policy_node acts on this grid of sim_node's time)."""
    return max(1, int(round(1.0 / rate_hz / physics_dt))) * physics_dt


def check_probability_sigma(eps: float, sigma: float) -> None:
    if not 0.0 <= eps <= 1.0:
        raise ValueError(f"GraspEnv: eps must be in [0, 1], got {eps}")
    if not sigma >= 0.0:
        raise ValueError(f"GraspEnv: sigma must be >= 0, got {sigma}")
