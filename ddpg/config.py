"""Run configuration: pydantic models shared by the CLI, the TUI and the trainer.

Every model forbids unknown keys, so a typo in a preset or a ``--set`` fails loudly
instead of being ignored.
"""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from ddpg.envs import check_continuous_env


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)


class UniformStrategy(_Model):
    """The paper's baseline: i.i.d. uniform over the stored transitions."""

    kind: Literal["uniform"] = "uniform"


class SoftmaxStrategy(_Model):
    """p_i = softmax(|r_i - mean(r)| / beta) over every stored transition (eqs. 4-5)."""

    kind: Literal["softmax"] = "softmax"
    beta: float = Field(1.0, gt=0, description="temperature; larger is closer to uniform")


class StratifiedStrategy(_Model):
    """Episodes go to a good or a bad part by their return against mean + x*std (eq. 6)."""

    kind: Literal["stratified"] = "stratified"
    x: float = Field(0.5, ge=-10, le=10, description="threshold offset in rolling std units")
    ratio: float = Field(0.7, ge=0, le=1, description="share of each batch taken from the good part")
    window: int = Field(50, ge=2, le=100_000, description="episodes in the rolling threshold")


DEFAULT_BETA_STEPS = 100_000  # per's annealing horizon when neither it nor the budget gives one


class PerStrategy(_Model):
    """Proportional prioritized replay (Schaul et al. 2015): P(i) = p_i^alpha / sum_j p_j^alpha
    with p_i = |TD error_i| + eps, new transitions at the largest priority seen so far, and
    importance weights (N P(i))^-beta / max_j (N P(j))^-beta on the critic loss.

    beta anneals linearly with the transitions added (env steps): beta0 at the start, 1 after
    ``beta_steps``. ``beta_steps`` None means the run's budget: ``train.steps``, or with an
    ``episodes`` budget ``episodes`` times the env's time limit, or DEFAULT_BETA_STEPS when
    that is unknown (``RunConfig.step_budget``)."""

    kind: Literal["per"] = "per"
    alpha: float = Field(0.6, ge=0, le=1, description="priority exponent; 0 is uniform")
    beta0: float = Field(0.4, ge=0, le=1, description="initial importance-sampling exponent")
    beta_steps: int | None = Field(
        None, ge=1, le=1_000_000_000, description="env steps over which beta anneals to 1 (None: the run's budget)"
    )
    eps: float = Field(1e-6, gt=0, le=1, description="added to |TD error|, so no priority is 0")


Strategy = Annotated[
    Union[UniformStrategy, SoftmaxStrategy, StratifiedStrategy, PerStrategy],
    Field(discriminator="kind"),
]
STRATEGY_KINDS = ("uniform", "softmax", "stratified", "per")


class EnvConfig(_Model):
    id: str = Field("Pendulum-v1", min_length=1, max_length=200)

    @field_validator("id")
    @classmethod
    def _continuous(cls, env_id: str) -> str:
        check_continuous_env(env_id)
        return env_id


class NoiseConfig(_Model):
    """Exploration noise, in the actor's [-1, 1] action scale."""

    kind: Literal["gaussian", "ou"] = "gaussian"
    sigma: float = Field(0.1, ge=0, le=10)
    theta: float = Field(0.15, ge=0, le=10, description="OU mean reversion")
    dt: float = Field(1e-2, gt=0, le=1, description="OU time step")


class AgentConfig(_Model):
    hidden: list[Annotated[int, Field(ge=1, le=4096)]] = Field(
        default_factory=lambda: [256, 256], min_length=1, max_length=8
    )
    actor_lr: float = Field(1e-3, gt=0, le=1)
    critic_lr: float = Field(1e-3, gt=0, le=1)
    gamma: float = Field(0.98, ge=0, le=1)
    tau: float = Field(0.005, gt=0, le=1, description="soft target update rate")
    batch_size: int = Field(256, ge=1, le=65_536)
    target_networks: bool = Field(True, description="off: bootstrap from the online networks")
    batch_norm: bool = Field(False, description="batch normalization in actor and critic")
    noise: NoiseConfig = Field(default_factory=NoiseConfig)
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
    def _fused_has_no_batch_norm(self) -> "AgentConfig":
        if self.implementation == "fused" and self.batch_norm:
            raise ValueError("agent.implementation 'fused' has no batch normalization; use 'autograd'")
        if self.device == "cuda" and self.resolved_implementation != "fused":
            raise ValueError("agent.device 'cuda' needs the fused update (no batch_norm, implementation fused)")
        return self

    @property
    def resolved_implementation(self) -> str:
        return self.implementation or ("autograd" if self.batch_norm else "fused")


class BufferConfig(_Model):
    size: int = Field(1_000_000, ge=1, le=100_000_000)
    strategy: Strategy = Field(default_factory=UniformStrategy)


class TrainConfig(_Model):
    """The budget is either ``steps`` or ``episodes``; giving ``episodes`` drops the default ``steps``."""

    steps: int | None = Field(20_000, ge=1, le=1_000_000_000)
    episodes: int | None = Field(None, ge=1, le=100_000_000)
    warmup_steps: int = Field(1_000, ge=0, description="random actions before learning starts")
    eval_every: int = Field(2_000, ge=1, description="env steps between noise-free evaluations")
    eval_episodes: int = Field(5, ge=1, le=1_000)
    log_every: int = Field(250, ge=1, description="env steps between loss reports")
    checkpoint_every: int = Field(10, ge=1, description="episodes between checkpoints (and one at the end)")
    seed: int = Field(0, ge=0, le=2**31 - 1)
    # One thread by default: two processes each spinning torch's default of one thread per
    # core on a shared 2-core machine slowed both by 50-100x; one thread costs ~25% alone.
    threads: int = Field(1, ge=1, le=256, description="torch intra-op threads")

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
    description: str = Field("", max_length=2_000)
    env: EnvConfig = Field(default_factory=EnvConfig)
    agent: AgentConfig = Field(default_factory=AgentConfig)
    buffer: BufferConfig = Field(default_factory=BufferConfig)
    train: TrainConfig = Field(default_factory=TrainConfig)

    def strategy_summary(self) -> str:
        """Short human label, e.g. ``stratified x=-0.5 ratio=0.7``."""
        s = self.buffer.strategy
        if isinstance(s, SoftmaxStrategy):
            return f"softmax beta={s.beta:g}"
        if isinstance(s, StratifiedStrategy):
            return f"stratified x={s.x:g} ratio={s.ratio:g}"
        if isinstance(s, PerStrategy):
            return f"per alpha={s.alpha:g} beta0={s.beta0:g}"
        return "uniform"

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
