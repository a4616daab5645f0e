"""Gymnasium environments: the continuous-action check, creation and seeding."""

from __future__ import annotations

import difflib
import warnings
from functools import lru_cache

import gymnasium as gym
import numpy as np

from ddpg.envs.gl_platform import choose_platform

# Shown first in pickers; any other registered continuous-action id works too.
FEATURED_ENVS = ("Pendulum-v1", "BipedalWalker-v3")


class EnvNotCreatable(ValueError):
    """A registered env this machine cannot make: its package (mujoco, box2d) is missing.
    A matter of the machine, like a GPU, not of the config that names it."""


@lru_cache(maxsize=64)
def _action_space_name(env_id: str) -> str:
    """'' for a Box action space, else the space's repr. Raises ValueError if unusable."""
    if env_id not in gym.registry:
        by_folded = {k.casefold(): k for k in gym.registry}  # configuration.nearest's rule; envs sit below it
        close = [by_folded[c] for c in difflib.get_close_matches(env_id.casefold(), list(by_folded), n=3)]
        hint = f"; did you mean {' or '.join(map(repr, close))}?" if close else "; `gymnasium.pprint_registry()` lists them"
        raise ValueError(f"{env_id!r} is not a registered gymnasium environment{hint}")
    try:
        env = create_env(env_id)
    except Exception as exc:  # missing extras such as box2d or mujoco
        raise EnvNotCreatable(f"{env_id!r} cannot be created here: {exc}") from None
    try:
        space = env.action_space
        if isinstance(space, gym.spaces.Box) and len(space.shape) == 1:
            if not (np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))):
                return f"{space!r} (unbounded)"
            return ""
        return repr(space)
    finally:
        env.close()


def check_continuous_env(env_id: str) -> None:
    """Raises ValueError for an id that is not registered, or whose action space is not a
    bounded Box; EnvNotCreatable (a ValueError) where it cannot be made here."""
    bad = _action_space_name(env_id)
    if bad:
        raise ValueError(
            f"{env_id!r} has action space {bad}; DDPG needs a bounded continuous (Box) action space"
        )


def continuous_env_ids() -> list[str]:
    """Featured ids first, then every other registered id this machine can create with a
    bounded Box action space (each is created once, then cached)."""
    usable = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gymnasium's deprecation notices for old versions
        for env_id in [*FEATURED_ENVS, *sorted(k for k in gym.registry if k not in FEATURED_ENVS)]:
            try:
                check_continuous_env(env_id)
            except ValueError:
                continue
            usable.append(env_id)
    return usable


class FreshBox2DWorld(gym.Wrapper):
    """Give every episode a new Box2D world.

    Box2D keeps solver caches across the bodies it destroys, so gymnasium's Box2D envs
    (BipedalWalker, LunarLander, CarRacing) simulate an episode slightly differently
    depending on the episodes before it. With a new world per episode, an episode depends
    only on the env's random stream and the actions, which is what lets a resumed run
    repeat the uninterrupted one exactly.
    """

    def reset(self, **kwargs):
        inner = self.env.unwrapped
        inner._destroy()
        old = inner.world
        inner.world = type(old)(gravity=old.gravity, doSleep=old.allowSleeping)
        return self.env.reset(**kwargs)


class HullPosition(gym.Wrapper):
    """Report the hull's x coordinate as ``info["x_position"]``, as MuJoCo's locomotion envs
    report their torso's, for Box2D walkers (BipedalWalker) whose info has no position."""

    def _with_position(self, info: dict) -> dict:
        info["x_position"] = float(self.env.unwrapped.hull.position.x)  # each step's info is its own dict
        return info

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return obs, self._with_position(info)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._with_position(info)


def _uses_box2d(env: gym.Env) -> bool:
    world = getattr(env.unwrapped, "world", None)
    return type(world).__module__.startswith("Box2D") and hasattr(env.unwrapped, "_destroy")


class MujocoWarning(UserWarning):
    """A warning of MuJoCo's own, such as an unstable simulation ("Nan, Inf or huge value")."""


class MujocoDeprecationWarning(DeprecationWarning):
    """MuJoCo's notice of a deprecated attribute in a model file: gymnasium's files, not the
    user's (HalfCheetah-v5's ``settotalmass``), so hidden by Python's default filters."""


def _warn(message: str) -> None:
    text = message.strip()
    category = MujocoDeprecationWarning if "deprecated" in text else MujocoWarning
    # Attributed here, not to gymnasium's frame below: gymnasium shows its modules' deprecations.
    warnings.warn(f"MuJoCo: {text}", category, stacklevel=1)


@lru_cache(maxsize=1)
def _route_mujoco_warnings() -> None:
    """MuJoCo prints its warnings on the terminal, over a dashboard, and appends them to
    MUJOCO_LOG.TXT in the working folder (HalfCheetah-v5's model has one, at every load);
    they go to Python's warnings instead, once a process, unless the user set a handler."""
    try:
        import mujoco
    except ImportError:
        return  # gym.make says what is missing
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_warn)


def uses_mujoco(env_id: str) -> bool:
    """Whether a registered env is simulated by MuJoCo (its entry point's module path says so)."""
    spec = gym.registry.get(env_id)
    entry = spec.entry_point if spec else ""
    module = entry.split(":")[0] if isinstance(entry, str) else getattr(entry, "__module__", "")
    return "mujoco" in module.split(".")


def create_env(env_id: str, render_mode: str | None = None) -> gym.Env:
    """``gym.make``, the process readied for a MuJoCo env first: MuJoCo's warnings routed,
    and, to render, an OpenGL platform chosen (``ddpg.envs.gl_platform``: raises NoRenderer)."""
    if uses_mujoco(env_id):
        _route_mujoco_warnings()
        if render_mode is not None:
            choose_platform()
    return gym.make(env_id, render_mode=render_mode) if render_mode else gym.make(env_id)


def make_env(env_id: str, seed: int, render_mode: str | None = None) -> gym.Env:
    """Create an env whose first reset and whose action space are seeded from ``seed``. Where
    the env can tell how far its body got, ``info["x_position"]`` says it (``EpisodeProgress``)."""
    env = create_env(env_id, render_mode)
    if _uses_box2d(env):
        env = FreshBox2DWorld(env)
        if hasattr(env.unwrapped, "hull"):
            env = HullPosition(env)
    env.action_space.seed(seed)
    env.reset(seed=seed)
    return env


class EpisodeProgress:
    """How far an episode carried the body along x: the last ``info["x_position"]`` minus the
    first (the reset's, or the first step's where the reset reports none). None for an env
    that reports no position. It tells a walker that stands still without falling (return
    near 0, distance near 0) from one that walks."""

    def __init__(self) -> None:
        self.start: float | None = None
        self.last: float | None = None

    def begin(self, info: dict) -> None:
        self.start = self.last = _x_position(info)

    def step(self, info: dict) -> None:
        x = _x_position(info)
        if x is None:
            return
        if self.start is None:
            self.start = x
        self.last = x

    @property
    def distance(self) -> float | None:
        return None if self.start is None else self.last - self.start


def _x_position(info: dict) -> float | None:
    x = info.get("x_position")
    return None if x is None else float(x)
