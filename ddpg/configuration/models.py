"""Run configuration: pydantic models shared by the CLI, the TUI and the trainer.

Every model forbids unknown keys (``ConfigModel``). The strategies are declared in
``ddpg.strategies``: a config's strategy is any registered one, chosen by its ``kind``.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, GetCoreSchemaHandler, ValidationInfo, field_validator, model_validator

from ddpg import strategies
from ddpg.strategies.base import StrategyModel
from ddpg.strict_model import ConfigModel as _Model

__all__ = [
    "READ_ONLY_BY", "AgentConfig", "BufferConfig", "EnvConfig", "NoiseConfig", "RunConfig", "Strategy", "TrainConfig", "stored_config",
]


class _RegisteredStrategies:
    """Validates as the union of the registered strategies (``ddpg.strategies``), read when the
    schema is built: the models using it are rebuilt when the registry changes."""

    def __get_pydantic_core_schema__(self, source, handler: GetCoreSchemaHandler):
        return handler.generate_schema(strategies.union())


Strategy = Annotated[StrategyModel, _RegisteredStrategies()]


class EnvConfig(_Model):
    id: str = Field("Pendulum-v1", min_length=1, max_length=200,
                    description="gymnasium environment id, with a bounded continuous action space")

    @field_validator("id")
    @classmethod
    def _usable_here(cls, env_id: str, info: ValidationInfo) -> str:
        """A config given here must name a registered env with continuous actions. Whether
        this machine can make it (its package, mujoco say, is installed) is checked before a
        run starts (``ddpg.run.preflight``), as a GPU is, so a preset of a MuJoCo env still reads
        and lists where MuJoCo is missing. A stored config (``stored_config``) skips the
        check, so runs of an env not registered here still list, export and compare."""
        if not (info.context or {}).get("stored"):
            from ddpg.envs.make import (  # gymnasium: not for commands that only read
                EnvNotCreatable,
                check_continuous_env,
            )

            try:
                check_continuous_env(env_id)
            except EnvNotCreatable:
                pass
        return env_id


class NoiseConfig(_Model):
    """Exploration noise, in the actor's [-1, 1] action scale."""

    kind: Literal["gaussian", "ou"] = Field("gaussian", description="gaussian, or Ornstein-Uhlenbeck (the paper's)")
    sigma: float = Field(0.1, ge=0, le=10, description="noise scale")
    theta: float = Field(0.15, ge=0, le=10, description="OU mean reversion")
    dt: float = Field(1e-2, gt=0, le=1, description="OU time step")


class AgentConfig(_Model):
    """The networks and the update: DDPG's, or TD3's (``algorithm``).

    TD3 (Fujimoto, van Hoof and Meger 2018) changes DDPG's update in three ways, and only
    ``algorithm = "td3"`` reads the fields that set them: a second critic, the target taking
    the smaller of the two target critics' values; target policy smoothing, Gaussian noise of
    std ``policy_noise`` clipped to ±``noise_clip`` added to the target actor's action (in the
    actor's [-1, 1] scale, then clipped to it); and the actor and every target network updated
    once per ``policy_delay`` critic updates. The actor ascends the first critic, and the
    evaluations' value check reads the first critic too.

    ``critic_weight_decay`` is the L2 penalty on the critic of the paper (Lillicrap et al. 2015,
    section 7: 1e-2), coupled as torch's ``Adam(weight_decay=...)`` couples it: ``decay * w``
    is added to each weight's gradient before Adam's moments, the gradient of
    ``decay / 2 * ||W||^2`` added to the critic's loss. It decays the weight matrices of every
    layer of the critic, the output layer's too, and neither biases nor batch-norm scales
    (the usual reading of "weight decay"); the actor is never decayed.

    ``critic_action_layer`` is where the action enters the critic: 1, with the state at its
    input, or 2, the paper's, at its second hidden layer, Q(s, a) = out(h2([h1(s), a])), which
    needs two hidden layers at least. With ``batch_norm`` and layer 2 the critic normalizes
    only the layers before the action joins (the state input and h1), as the paper did.
    """

    algorithm: Literal["ddpg", "td3"] = Field(
        "ddpg", description="the update: ddpg (Lillicrap et al. 2015) or td3 (Fujimoto et al. 2018)",
    )
    hidden: list[Annotated[int, Field(ge=1, le=4096)]] = Field(
        default_factory=lambda: [256, 256], min_length=1, max_length=8,
        description="hidden layer widths of actor and critic",
    )
    actor_lr: float = Field(1e-3, gt=0, le=1, description="actor Adam learning rate")
    critic_lr: float = Field(1e-3, gt=0, le=1, description="critic Adam learning rate")
    critic_weight_decay: float = Field(
        0.0, ge=0, le=1, description="L2 weight decay on the critic's weights, not its biases (Adam's "
        "coupled weight_decay); the paper's is 1e-2",
    )
    critic_action_layer: Literal[1, 2] = Field(
        1, description="where the action enters the critic: 1 at the input with the state, 2 at the "
        "second hidden layer (the paper's)",
    )
    gamma: float = Field(0.98, ge=0, le=1, description="discount factor")
    tau: float = Field(0.005, gt=0, le=1, description="soft target update rate")
    batch_size: int = Field(256, ge=1, le=65_536, description="transitions per update")
    target_networks: bool = Field(True, description="off: bootstrap from the online networks")
    policy_noise: float = Field(
        0.2, ge=0, le=10, description="td3: std of the target policy smoothing noise, in the [-1, 1] action scale",
    )
    noise_clip: float = Field(0.5, ge=0, le=10, description="td3: the smoothing noise is clipped to ± this")
    policy_delay: int = Field(
        2, ge=1, le=1_000, description="td3: critic updates per actor and target-network update",
    )
    batch_norm: bool = Field(False, description="batch normalization in actor and critic")
    noise: NoiseConfig = Field(default_factory=NoiseConfig, description="exploration noise")
    implementation: Literal["fused", "autograd"] | None = Field(
        None, description="update path; none: fused, or autograd where batch_norm needs it"
    )
    device: Literal["cpu", "cuda"] = Field(
        "cpu", description="where the networks train; cuda needs the fused path and a visible GPU",
    )
    matmul: Literal["auto", "float32", "bfloat16"] = Field(
        "auto", description="hidden layers' matrix products on the fused path; auto: bfloat16 "
        "where the CPU multiplies bfloat16 natively (AMX, AVX512-BF16), else float32",
    )

    @model_validator(mode="after")
    def _parts_fit_together(self) -> "AgentConfig":
        if self.implementation == "fused" and self.batch_norm:
            raise ValueError("agent.implementation 'fused' has no batch normalization; use 'autograd'")
        if self.device == "cuda" and self.resolved_implementation != "fused":
            raise ValueError("agent.device 'cuda' needs the fused update (no batch_norm, implementation fused)")
        if self.algorithm == "td3" and not self.target_networks:
            raise ValueError("agent.algorithm 'td3' needs target networks (agent.target_networks true): its "
                             "target takes the smaller of two target critics")
        if self.critic_action_layer > len(self.hidden):
            raise ValueError(f"agent.critic_action_layer {self.critic_action_layer} needs at least "
                             f"{self.critic_action_layer} hidden layers in agent.hidden (got {len(self.hidden)})")
        return self

    @property
    def resolved_implementation(self) -> str:
        return self.implementation or ("autograd" if self.batch_norm else "fused")


# The agent fields that only one algorithm reads, and which: the form shows them for that
# algorithm alone, and a preset of another need not pin them.
READ_ONLY_BY = {"policy_noise": "td3", "noise_clip": "td3", "policy_delay": "td3"}


def _default_strategy() -> StrategyModel:
    return strategies.get(strategies.DEFAULT_KIND)()


class BufferConfig(_Model):
    size: int = Field(1_000_000, ge=1, le=100_000_000, description="replay capacity in transitions (FIFO)")
    strategy: Strategy = Field(default_factory=_default_strategy, description="sampling strategy, chosen by its kind")


class TrainConfig(_Model):
    """The budget is either ``steps`` or ``episodes``; giving ``episodes`` drops the default ``steps``."""

    steps: int | None = Field(20_000, ge=1, le=1_000_000_000, description="budget in env steps")
    episodes: int | None = Field(None, ge=1, le=100_000_000, description="budget in episodes")
    warmup_steps: int = Field(1_000, ge=0, description="random actions before learning starts")
    eval_every: int = Field(2_000, ge=1, description="env steps between noise-free evaluations")
    eval_episodes: int = Field(5, ge=1, le=1_000, description="episodes per evaluation")
    log_every: int = Field(250, ge=1, description="env steps between loss reports")
    checkpoint_every: int = Field(10, ge=1, description="episodes between checkpoints (and one at the end)")
    final_eval_episodes: int = Field(
        10, ge=0, le=10_000, description="noise-free episodes on fresh env seeds that score the final and the best "
        "policy at the run's end (0: none)"
    )
    stop_at_return: float | None = Field(
        None, description="end the run once a periodic evaluation's mean return reaches this (None: train the budget)"
    )
    seed: int = Field(0, ge=0, le=2**31 - 1, description="seeds networks, noise, env and buffer")
    # "auto" by default, for a run alone; a sweep's trials train on one thread each whatever
    # this says (ddpg.run.threads): processes that each spin a thread per core on a shared
    # machine slow each other down far more than one thread costs a run alone.
    threads: Annotated[int, Field(ge=1, le=256)] | Literal["auto"] = Field(
        "auto", description="torch intra-op threads; auto: the cores a lone run may use that are not busy when it "
        "starts, up to 4, where the networks are wide enough to split (128 or more), else 1; a sweep's trials use 1",
    )

    @model_validator(mode="before")
    @classmethod
    def _episodes_replace_default_steps(cls, data):
        if isinstance(data, dict) and data.get("episodes") is not None and "steps" not in data:
            data = {**data, "steps": None}
        return data

    @model_validator(mode="after")
    def _one_budget(self) -> "TrainConfig":
        if (self.steps is None) == (self.episodes is None):
            raise ValueError("set exactly one of train.steps and train.episodes")
        return self


class RunConfig(_Model):
    description: str = Field("", max_length=2_000, description="free text shown with the run")
    env: EnvConfig = Field(default_factory=EnvConfig, description="the environment")
    agent: AgentConfig = Field(default_factory=AgentConfig, description="networks and the DDPG update")
    buffer: BufferConfig = Field(default_factory=BufferConfig, description="the replay buffer")
    train: TrainConfig = Field(default_factory=TrainConfig, description="budget, evaluation, checkpoints, seed")

    def strategy_summary(self) -> str:
        """Short human label, e.g. ``stratified x=-0.5 ratio=0.7``."""
        return self.buffer.strategy.summary()

    def step_budget(self, max_episode_steps: int | None = None) -> int | None:
        """The run's length in env steps: ``train.steps``, or ``train.episodes`` times the env's
        time limit (an upper bound) when that is given; None when unknown. ``per`` anneals
        beta over it when its ``beta_steps`` is None."""
        t = self.train
        if t.steps is not None:
            return t.steps
        if max_episode_steps is not None and max_episode_steps >= 1:
            return t.episodes * max_episode_steps
        return None


def _rebuild_on_new_strategies() -> None:
    BufferConfig.model_rebuild(force=True)
    RunConfig.model_rebuild(force=True)


strategies.on_change(_rebuild_on_new_strategies)


def stored_config(config_json: str) -> RunConfig:
    """A config read back from the run store or a checkpoint: validated in full except for
    whether its env can be made on this machine."""
    return RunConfig.model_validate_json(config_json, context={"stored": True})
