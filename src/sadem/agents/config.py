"""Agent presets (frozen dataclasses, chosen by name) and the model factory."""

from __future__ import annotations

import inspect
from dataclasses import asdict, dataclass, fields, is_dataclass, replace
from typing import Any

from sadem.agents.hybrid import (
    HACMAN_SPEC,
    HIGH_LEVEL_OBJECT_SPEC,
    HIGH_LEVEL_SPEC,
    LAMBDA_INVERSE_TEMPERATURE,
    LAMBDA_TABLE1_LITERAL,
    LOW_LEVEL_SPEC,
    OBJECT_FRAME,
    ObservationSpec,
)
from sadem.envs.manipulate import HINT, SOFTNESS
from sadem.nets.pointnet2 import CPU, MID, PAPER, PointNet2Config


@dataclass(frozen=True)
class AgentConfig:
    """Everything that defines a hybrid TD3 agent; Table 1 (low level) by default.

    ``n_object_points`` / ``n_env_points`` are the cloud sizes the preset asks of the
    environment (the networks read the actual sizes from the observation space); for
    the high-level agent ``n_object_points`` is the size of the grasp-prior cloud.

    ``final_learning_rate``: when set, the learning rate decays linearly from
    ``learning_rate`` to it over each ``learn()`` call (SB3's progress); ``None`` keeps it
    constant (Table 1).

    ``softmax_lambda``: lambda of the point selection softmax(lambda q). The default is
    :data:`~sadem.agents.hybrid.LAMBDA_INVERSE_TEMPERATURE` (10, Table 1's "temperature
    0.1" read as a temperature, q / 0.1, as HACman's code does), not the literal
    lambda = 0.1 (:data:`~sadem.agents.hybrid.LAMBDA_TABLE1_LITERAL`, still available by
    name: ``get_preset(name, softmax_lambda="table1-literal")``). The reason is the reward
    scale of the low-level env: returns are sums of distances in metres, so Q differences
    between points are below 1, and lambda = 0.1 makes the training-time selection, the
    bootstrap of Eq. 4 and the weights of Eq. 3 uniform over the points (exp(0.1 dq) < 1.1).
    On the synthetic tasks, whose greedy policies are what is scored, both values learn
    alike (``docs/history.md``), so that test does not decide it.

    ``demo_ratio`` / ``bc_weight``: the share of each batch drawn from demonstrations and
    the weight of the actor's behaviour-cloning term on them (both 0 without
    demonstrations; see :class:`~sadem.agents.td3.HybridTD3`); ``margin_weight``,
    ``margin``, ``margin_radius``: DQfD's large-margin term on the critics for them.
    ``bootstrap``: Eq. 4's next-state value, ``softmax`` (the paper's expectation) or
    ``greedy``; ``n_step``: the length of its return windows (1, the paper's one-step
    target; see :class:`~sadem.agents.td3.HybridReplayBuffer`); ``goal_relabel``: the
    fraction of online transitions relabelled with a later upright state as the goal
    (0, the paper's; :mod:`sadem.agents.relabel`).
    ``algorithm``: ``hybrid-td3`` (SA-DEM's per-point agent) or ``td3`` (the "regress
    contact motion" baseline, :mod:`sadem.agents.regress`); ``action_mode``: the
    Manipulate-v0 action the agent is trained on (``point``, or ``contact`` for td3).
    """

    name: str
    backbone: PointNet2Config
    actor_hidden: tuple[int, ...]
    critic_hidden: tuple[int, ...]
    n_object_points: int = 256
    n_env_points: int = 256
    spec: ObservationSpec = LOW_LEVEL_SPEC
    param_kind: str = "unit"
    condition_actor: bool = False
    batch_size: int = 64
    learning_rate: float = 1e-4
    final_learning_rate: float | None = None
    gamma: float = 0.99
    tau: float = 0.005
    critic_updates_per_step: float = 2.0
    actor_updates_per_step: float = 0.5
    learning_starts: int = 10_000
    softmax_lambda: float = LAMBDA_INVERSE_TEMPERATURE
    epsilon: float = 0.0
    exploration_noise: float = 0.1
    target_policy_noise: float = 0.2
    target_noise_clip: float = 0.5
    demo_ratio: float = 0.0
    bc_weight: float = 0.0
    margin_weight: float = 0.0
    margin: float = 0.05
    margin_radius: float = 0.01
    bootstrap: str = "softmax"
    n_step: int = 1
    goal_relabel: float = 0.0
    buffer_size: int = 100_000
    algorithm: str = "hybrid-td3"
    action_mode: str = "point"

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def with_critic_updates(self, critic_updates_per_step: float) -> AgentConfig:
        """This config at ``critic_updates_per_step``, the actor at the same actor : critic
        ratio (Table 1's 1 : 4 by default)."""
        ratio = self.actor_updates_per_step / self.critic_updates_per_step
        return replace(
            self,
            critic_updates_per_step=critic_updates_per_step,
            actor_updates_per_step=critic_updates_per_step * ratio,
        )

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AgentConfig:
        fields = dict(data)
        fields["backbone"] = PointNet2Config.from_dict(fields["backbone"])
        fields["spec"] = ObservationSpec.from_dict(fields["spec"])
        fields["actor_hidden"] = tuple(fields["actor_hidden"])
        fields["critic_hidden"] = tuple(fields["critic_hidden"])
        return cls(**fields)


# The cpu preset in the object-centric frame (OBJECT_FRAME): the same networks, radii in
# its decimetre units (5 cm and 15 cm neighbourhoods), the env cloud cropped to the 64
# points nearest the object and three quarters of the centres on the object.
CPU_OBJECT = AgentConfig(
    name="cpu-object",
    backbone=replace(CPU, sa=(replace(CPU.sa[0], radius=0.5), replace(CPU.sa[1], radius=1.5))),
    actor_hidden=(32,),
    critic_hidden=(32,),
    n_object_points=128,
    n_env_points=128,
    spec=replace(LOW_LEVEL_SPEC, frame=OBJECT_FRAME),
)

# cpu-object that also observes the object's stiffness (Manipulate-v0's "softness" key,
# observe_stiffness=True), a condition of the critic as the action type is; the paper's
# low level does not see it.
CPU_OBJECT_STIFFNESS = replace(
    CPU_OBJECT,
    name="cpu-object-stiffness",
    spec=replace(CPU_OBJECT.spec, conditions=(*CPU_OBJECT.spec.conditions, SOFTNESS)),
)

# cpu-object-stiffness that also reads the scripted strategies' proposal at every point
# (ScriptedHint's "scripted_hint" key: a bump at the proposed point, the proposed
# direction): copying the reference strategy is one feature away, so the networks'
# capacity goes to where a demonstrator departs from it.
CPU_OBJECT_STIFFNESS_HINT = replace(
    CPU_OBJECT_STIFFNESS,
    name="cpu-object-stiffness-hint",
    spec=replace(
        CPU_OBJECT_STIFFNESS.spec,
        clouds=(
            replace(
                CPU_OBJECT_STIFFNESS.spec.clouds[0],
                features=(*CPU_OBJECT_STIFFNESS.spec.clouds[0].features, HINT),
            ),
            *CPU_OBJECT_STIFFNESS.spec.clouds[1:],
        ),
    ),
)

# cpu-object at twice the width (the MID backbone, two hidden layers of 64).
MID_OBJECT = AgentConfig(
    name="mid-object",
    backbone=replace(MID, sa=(replace(MID.sa[0], radius=0.5), replace(MID.sa[1], radius=1.5))),
    actor_hidden=(64, 64),
    critic_hidden=(64, 64),
    n_object_points=128,
    n_env_points=128,
    spec=replace(LOW_LEVEL_SPEC, frame=OBJECT_FRAME),
)

# mid-object that observes the object's stiffness, as cpu-object-stiffness does.
MID_OBJECT_STIFFNESS = replace(
    MID_OBJECT, name="mid-object-stiffness", spec=CPU_OBJECT_STIFFNESS.spec
)

PRESETS: dict[str, AgentConfig] = {
    # HACman-sized backbone: for a GPU, or patience.
    "paper": AgentConfig(
        name="paper", backbone=PAPER, actor_hidden=(128, 128), critic_hidden=(128, 128)
    ),
    # Light enough for >= 10 env steps/s at Table 1's update ratio on 2 CPU cores.
    "cpu": AgentConfig(
        name="cpu",
        backbone=CPU,
        actor_hidden=(32,),
        critic_hidden=(32,),
        n_object_points=128,
        n_env_points=128,
    ),
    # The high-level agent (Table 1's high-level column): MI-EF on the cpu backbone; the
    # environment cloud of Decide-v0 (256 points) and a grasp-prior cloud of 128 points.
    "high-cpu": AgentConfig(
        name="high-cpu",
        backbone=CPU,
        actor_hidden=(32,),
        critic_hidden=(32,),
        n_object_points=128,
        n_env_points=256,
        spec=HIGH_LEVEL_SPEC,
        param_kind="tanh",
        batch_size=128,
        learning_starts=5000,
    ),
    # high-cpu with the environment cloud in the object's frame (HIGH_LEVEL_OBJECT_SPEC):
    # the plane points' features are their offsets from the object.
    "high-cpu-object": AgentConfig(
        name="high-cpu-object",
        backbone=CPU,
        actor_hidden=(32,),
        critic_hidden=(32,),
        n_object_points=128,
        n_env_points=256,
        spec=HIGH_LEVEL_OBJECT_SPEC,
        param_kind="tanh",
        batch_size=128,
        learning_starts=5000,
    ),
    # HACman (Zhou et al. 2023) at the cpu preset's size: its observation and scene
    # normalisation (HACMAN_SPEC), its softmax temperature 0.1 (lambda 10, as ours) and
    # epsilon-greedy point choice 0.1 (hacman/algos/setup_location_policy.py); radii in
    # its cube's units (the bin's half-width is about one unit: 0.1 m ~ 0.33, 0.3 m ~ 1).
    # Trained on poke targets only (train low --action-type poke).
    "hacman-cpu": AgentConfig(
        name="hacman-cpu",
        backbone=replace(
            CPU,
            sa=(replace(CPU.sa[0], radius=0.33), replace(CPU.sa[1], radius=1.0)),
        ),
        actor_hidden=(32,),
        critic_hidden=(32,),
        n_object_points=128,
        n_env_points=128,
        spec=HACMAN_SPEC,
        epsilon=0.1,
    ),
    # The "regress contact motion" baseline: plain TD3 on the cpu backbone, pooled.
    "regress-cpu": AgentConfig(
        name="regress-cpu",
        backbone=CPU,
        actor_hidden=(32,),
        critic_hidden=(32,),
        n_object_points=128,
        n_env_points=128,
        algorithm="td3",
        action_mode="contact",
    ),
    "cpu-object": CPU_OBJECT,
    "cpu-object-stiffness": CPU_OBJECT_STIFFNESS,
    "cpu-object-stiffness-hint": CPU_OBJECT_STIFFNESS_HINT,
    # regress-cpu in cpu-object's frame and networks, the contact regressed relative to
    # the object (Manipulate-v0's "object-contact").
    "regress-object": replace(
        CPU_OBJECT, name="regress-object", algorithm="td3", action_mode="object-contact"
    ),
    "mid-object": MID_OBJECT,
    "mid-object-stiffness": MID_OBJECT_STIFFNESS,
}


# Named values of ``softmax_lambda`` (see AgentConfig).
SOFTMAX_LAMBDAS: dict[str, float] = {
    "table1-literal": LAMBDA_TABLE1_LITERAL,
    "inverse-temperature": LAMBDA_INVERSE_TEMPERATURE,
}


def get_preset(name: str, **overrides: Any) -> AgentConfig:
    """A preset by name, with optional field overrides. Unknown names raise ValueError.

    ``softmax_lambda`` may be given by name (a key of :data:`SOFTMAX_LAMBDAS`).
    """
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; expected one of {sorted(PRESETS)}")
    lam = overrides.get("softmax_lambda")
    if isinstance(lam, str):
        if lam not in SOFTMAX_LAMBDAS:
            raise ValueError(
                f"unknown softmax_lambda {lam!r}; expected one of {sorted(SOFTMAX_LAMBDAS)}"
            )
        overrides["softmax_lambda"] = SOFTMAX_LAMBDAS[lam]
    return replace(PRESETS[name], **overrides) if overrides else PRESETS[name]


def _parameters(cls: type) -> set[str]:
    return set(inspect.signature(cls.__init__).parameters)


def _jsonable(value: Any) -> Any:
    if is_dataclass(value):
        return asdict(value)
    return list(value) if isinstance(value, tuple) else value


def policy_kwargs(config: AgentConfig) -> dict[str, Any]:
    """``policy_kwargs`` for :class:`~sadem.agents.td3.HybridPolicy`: every field of
    ``config`` that the policy takes, JSON-serialisable (SB3 saves them in the zip)."""
    from sadem.agents.policy import HybridPolicy

    names = _parameters(HybridPolicy)
    return {f.name: _jsonable(getattr(config, f.name)) for f in fields(config) if f.name in names}


def make_model(
    config: AgentConfig,
    env: Any,
    seed: int | None = None,
    tensorboard_log: str | None = None,
    verbose: int = 0,
    device: str = "auto",
) -> Any:
    """A fresh :class:`~sadem.agents.td3.HybridTD3` for ``config`` on ``env``.

    Every field of ``config`` that :class:`~sadem.agents.td3.HybridTD3` or
    :class:`~sadem.agents.td3.HybridPolicy` takes is passed on by name, so a new
    hyperparameter is a field here and a parameter there.
    """
    if config.algorithm == "td3":
        from sadem.agents.regress import make_regress_model

        return make_regress_model(
            config, env, seed=seed, tensorboard_log=tensorboard_log, verbose=verbose, device=device
        )
    from stable_baselines3.common.utils import LinearSchedule

    from sadem.agents.td3 import HybridTD3

    names = _parameters(HybridTD3) - {"policy", "env", "policy_kwargs"}
    kwargs = {f.name: getattr(config, f.name) for f in fields(config) if f.name in names}
    if config.final_learning_rate is not None:
        kwargs["learning_rate"] = LinearSchedule(
            config.learning_rate, config.final_learning_rate, 1.0
        )
    return HybridTD3(
        "HybridPolicy",
        env,
        policy_kwargs=policy_kwargs(config),
        tensorboard_log=tensorboard_log,
        verbose=verbose,
        seed=seed,
        device=device,
        **kwargs,
    )


def algorithm_class(preset: str) -> type:
    """The Stable-Baselines3 class of a preset's models (for loading checkpoints)."""
    from sadem.agents.regress import ContactTD3
    from sadem.agents.td3 import HybridTD3

    classes = {"hybrid-td3": HybridTD3, "td3": ContactTD3}
    return classes[get_preset(preset).algorithm]
