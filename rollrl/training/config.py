"""Experiment configs: typed, validated, loaded strictly from YAML with inheritance.

A config file is a YAML mapping with the sections below; ``inherit: other.yaml`` (a path
relative to the file, or a list of them) deep-merges the named files first, so a variant is a
few lines.  Loading is strict: an unknown key, a wrong type or an impossible value stops with a
:class:`ConfigError` that names the key and the file.  Environment keyword arguments are
checked against the environment's constructor signature.

Sections (every field documented on its dataclass):

- ``env``: :class:`EnvConfig` (gymnasium id, keyword arguments incl. reward weights)
- ``policy``: :class:`PolicyConfig` (network)
- ``ppo``: :class:`PPOConfig` (stable-baselines3 PPO hyperparameters)
- ``train``: :class:`TrainConfig` (steps, envs, seed, evaluation and checkpoint periods)
- ``eval``: :class:`EvalConfig` (the suite and contenders of ``eval.py``)
- ``curriculum``: :class:`CurriculumConfig` (an optional schedule of a task setting)
- ``imitation``: :class:`ImitationConfig` (optional cloning of the planner before PPO)
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from rollrl.errors import RollrlError


class ConfigError(RollrlError, ValueError):
    """A config file is invalid; the message names the key and the file."""


def parse_assignment(text: str, option: str, example: str = "KEY=VALUE") -> tuple[str, Any]:
    """A command-line ``KEY=VALUE`` (train.py ``--set``, eval.py ``--env``, …) → (KEY, value).

    The value is YAML (``0.03``, ``true``, ``[1, 2]``).

    Raises:
        ConfigError: no ``=``, an empty key, or a value that is not valid YAML, naming
            ``option``, the text and the form expected (``example``).

    Example:
        >>> parse_assignment("max_lift_change=0.03", "--env")
        ('max_lift_change', 0.03)
    """
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"{option} {text!r}: expected {example}")
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or exc  # one line, not the marked source
        raise ConfigError(f"{option} {text!r}: the value is not valid YAML ({problem})") from None
    return key.strip(), value


@dataclass(frozen=True)
class EnvConfig:
    """The environment."""

    id: str = "rollrl/PlateBall-v0"
    """Gymnasium id of a registered rollrl environment."""
    kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of the environment (checked against its constructor)."""

    @property
    def config(self):
        """The env's typed configuration (:class:`rollrl.envs.task.EnvConfig`) of ``kwargs``.

        The flat YAML form is read here, once: a checkpoint's env reaches evaluation typed.

        Raises:
            InvalidInputError: an unregistered id, an env without a typed configuration, an
                unknown argument or a bad value (each named).
        """
        from rollrl.envs import env_class
        from rollrl.errors import InvalidInputError

        cls = env_class(self.id)
        if not hasattr(cls, "make_config"):
            raise InvalidInputError(f"env.id {self.id!r} has no typed configuration (rollrl's "
                                    "envs have one)")
        return cls.make_config(**self.kwargs)


@dataclass(frozen=True)
class PolicyConfig:
    """The actor-critic network."""

    net_arch: list[int] = field(default_factory=lambda: [128, 128])
    """Hidden layer sizes, shared by the policy and the value networks."""
    activation: str = "tanh"
    """Activation: tanh or relu."""
    recurrent: bool = False
    """An LSTM policy (sb3-contrib's RecurrentPPO, actor and critic LSTMs) before the MLP."""
    lstm_hidden_size: int = 64
    """LSTM state size, with ``recurrent``."""
    log_std_init: float = 0.0
    """Initial log σ of the Gaussian action noise (SB3's default 0: σ = 1 on actions in ±1)."""
    asymmetric: bool = False
    """Asymmetric actor–critic: the actor drops the env's ``critic_state`` field, the critic sees
    it (needs ``env.kwargs.critic_state: true``; :mod:`rollrl.training.policies`)."""

    def __post_init__(self):
        _check(_finite(self.log_std_init), "policy.log_std_init", "a finite number",
               self.log_std_init)
        _check(
            self.activation in ("tanh", "relu"),
            "policy.activation",
            "tanh or relu",
            self.activation,
        )
        _check(self.lstm_hidden_size >= 1, "policy.lstm_hidden_size", "≥ 1",
               self.lstm_hidden_size)
        _check(
            all(int(n) > 0 for n in self.net_arch),
            "policy.net_arch",
            "positive sizes",
            self.net_arch,
        )


@dataclass(frozen=True)
class PPOConfig:
    """stable-baselines3 PPO hyperparameters (their meaning is SB3's)."""

    learning_rate: float = 3e-4
    """Adam step size."""
    n_steps: int = 64
    """Rollout steps per env per update."""
    batch_size: int = 2048
    """Minibatch size."""
    n_epochs: int = 10
    """Epochs per update."""
    gamma: float = 0.98
    """Discount."""
    gae_lambda: float = 0.95
    """GAE λ."""
    clip_range: float = 0.2
    """PPO clip range."""
    ent_coef: float = 0.0
    """Entropy bonus weight."""
    vf_coef: float = 0.5
    """Value loss weight."""
    max_grad_norm: float = 0.5
    """Gradient clipping norm."""

    def __post_init__(self):
        for name in ("learning_rate", "gamma", "gae_lambda", "clip_range", "ent_coef", "vf_coef",
                     "max_grad_norm"):
            value = getattr(self, name)
            _check(_finite(value), f"ppo.{name}", "a finite number", value)
        _check(self.learning_rate > 0, "ppo.learning_rate", "> 0", self.learning_rate)
        _check(self.n_steps >= 1, "ppo.n_steps", "≥ 1", self.n_steps)
        _check(self.batch_size >= 2, "ppo.batch_size", "≥ 2", self.batch_size)
        _check(self.n_epochs >= 1, "ppo.n_epochs", "≥ 1", self.n_epochs)
        _check(0 < self.gamma <= 1, "ppo.gamma", "in (0, 1]", self.gamma)
        _check(0 <= self.gae_lambda <= 1, "ppo.gae_lambda", "in [0, 1]", self.gae_lambda)
        _check(self.clip_range > 0, "ppo.clip_range", "> 0", self.clip_range)
        _check(self.ent_coef >= 0, "ppo.ent_coef", "≥ 0", self.ent_coef)
        _check(self.vf_coef >= 0, "ppo.vf_coef", "≥ 0", self.vf_coef)
        _check(self.max_grad_norm > 0, "ppo.max_grad_norm", "> 0", self.max_grad_norm)


MAX_PROCESS_ENVS = 64
"""Most sub-envs of an env without a batched form (one worker process each)."""

MAX_SEED = 2**32 - 1
"""Largest seed: NumPy's global generator (seeded by SB3) takes 32-bit seeds."""

@dataclass(frozen=True)
class TrainConfig:
    """The training run."""

    total_timesteps: int = 3_000_000
    """Environment steps in all (summed over envs)."""
    n_envs: int = 128
    """Parallel sub-environments of the batched vector env."""
    seed: int = 0
    """Seed of the envs, the network initialization and PPO's sampling (0 … 2³² − 1)."""
    eval_every: int = 200_000
    """Evaluate on held-out goals every this many steps (0: never)."""
    eval_episodes: int = 200
    """Episodes per periodic evaluation."""
    checkpoint_every: int = 500_000
    """Save a checkpoint every this many steps (0: only at the end)."""
    normalize_observations: bool = True
    """Running mean/std normalization of observations (VecNormalize); saved with the model."""
    torch_threads: int = 1
    """torch.set_num_threads during training (1 keeps CPU learning curves reproducible)."""
    init_from: str = ""
    """A finished run folder (e.g. a committed agent, ``checkpoints/plateroll-seed0``) whose
    final policy (actor, critic and exploration noise) and observation statistics start this
    run instead of a fresh network: fine-tuning, e.g. in ``rollrl/PlateRollMuJoCo-v0``.  Its
    network (the ``policy`` section) and observation must be this config's; the optimizer
    starts afresh.  A path relative to the working directory (the repository root for the
    shipped configs, as for ``eval.py --checkpoint``); "" (the default): a fresh network."""

    def __post_init__(self):
        _check(self.total_timesteps >= 1, "train.total_timesteps", "≥ 1", self.total_timesteps)
        _check(self.n_envs >= 1, "train.n_envs", "≥ 1", self.n_envs)
        _check(0 <= self.seed <= MAX_SEED, "train.seed", f"in [0, {MAX_SEED}]", self.seed)
        _check(self.eval_every >= 0, "train.eval_every", "≥ 0", self.eval_every)
        _check(self.eval_episodes >= 1, "train.eval_episodes", "≥ 1", self.eval_episodes)
        _check(self.checkpoint_every >= 0, "train.checkpoint_every", "≥ 0", self.checkpoint_every)
        _check(self.torch_threads >= 1, "train.torch_threads", "≥ 1", self.torch_threads)
        _check(isinstance(self.init_from, str), "train.init_from", "a run folder's path (a "
               "string)", self.init_from)


CURRICULUM_FIELDS = ("goal_max_angle", "success_threshold")
"""Task settings a curriculum may schedule (they change the reset distribution or success)."""


@dataclass(frozen=True)
class CurriculumConfig:
    """A linear schedule of one task setting during training (off when ``field`` is empty).

    The training envs use ``start`` at step 0, moving linearly to ``end`` at step ``steps``;
    from then on the env's own configured value (``env.kwargs``, e.g. goal_max_angle None:
    goals uniform on SO(3)).  Periodic evaluation always uses the configured task.
    """

    field: str = ""
    """The scheduled setting: goal_max_angle or success_threshold; "" for no curriculum."""
    start: float = 0.0
    """Value at step 0."""
    end: float = 0.0
    """Value reached at step ``steps`` (then the configured value takes over)."""
    steps: int = 0
    """Length of the schedule in environment steps."""

    def __post_init__(self):
        if not self.field:
            return
        _check(self.field in CURRICULUM_FIELDS, "curriculum.field",
               f"one of {', '.join(CURRICULUM_FIELDS)} (or empty)", self.field)
        _check(_finite(self.start) and self.start > 0, "curriculum.start", "finite and > 0",
               self.start)
        _check(_finite(self.end) and self.end > 0, "curriculum.end", "finite and > 0", self.end)
        _check(self.steps >= 1, "curriculum.steps", "≥ 1", self.steps)

    def value(self, timesteps: int, configured):
        """The setting at ``timesteps``: the schedule, then ``configured``."""
        if timesteps >= self.steps:
            return configured
        return self.start + (self.end - self.start) * timesteps / self.steps


@dataclass(frozen=True)
class ImitationConfig:
    """Behaviour cloning of the in-env planner before PPO (off when ``demo_steps`` is 0).

    See :mod:`rollrl.training.imitation`.  Only for envs with a planner option (the rolling
    envs).
    """

    demo_steps: int = 0
    """Demonstration env steps (summed over envs); 0: no imitation."""
    n_envs: int = 64
    """Sub-envs collecting demonstrations."""
    planner: dict[str, Any] = field(default_factory=lambda: {"method": "continuation"})
    """The demonstrating planner: fields of rollrl.envs.PlannerConfig (``truth: true`` for the
    true-shape planner as a privileged teacher)."""
    env: dict[str, Any] = field(default_factory=dict)
    """Env arguments that differ in the demonstrations only (e.g. ``hard_weight``: where the
    demonstrations are drawn); over ``env.kwargs``; the observation layout must not change."""
    epochs: int = 20
    """Passes over the demonstrations."""
    batch_size: int = 256
    """Minibatch size."""
    learning_rate: float = 1e-3
    """Adam step size of the cloning."""

    def __post_init__(self):
        _check(self.demo_steps >= 0, "imitation.demo_steps", "≥ 0", self.demo_steps)
        _check(self.n_envs >= 1, "imitation.n_envs", "≥ 1", self.n_envs)
        _check(self.epochs >= 1, "imitation.epochs", "≥ 1", self.epochs)
        _check(self.batch_size >= 1, "imitation.batch_size", "≥ 1", self.batch_size)
        _check(_finite(self.learning_rate) and self.learning_rate > 0, "imitation.learning_rate",
               "finite and > 0", self.learning_rate)
        if self.demo_steps:
            from rollrl.envs.planner import PlannerConfig

            try:
                PlannerConfig.from_value(dict(self.planner))
            except (TypeError, ValueError) as exc:
                raise _Invalid(f"imitation.planner: {exc}") from None


@dataclass(frozen=True)
class EvalConfig:
    """Defaults of ``eval.py`` for checkpoints of this config."""

    suite: str = "plateball-test"
    """Task suite (see rollrl.evaluation.suites)."""
    episodes: int = 200
    """Episodes of the suite."""
    compare: list[str] = field(default_factory=lambda: ["continuation", "random"])
    """Contenders run beside the agent."""

    def __post_init__(self):
        _check(self.episodes >= 1, "eval.episodes", "≥ 1", self.episodes)


@dataclass(frozen=True)
class ExperimentConfig:
    """A whole experiment: what ``train.py --config FILE`` runs."""

    name: str = "experiment"
    """Short name, used for the run folder: a plain file name (letters, digits, ``._-``)."""
    env: EnvConfig = field(default_factory=EnvConfig)
    """The environment."""
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    """The network."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO hyperparameters."""
    train: TrainConfig = field(default_factory=TrainConfig)
    """The run."""
    eval: EvalConfig = field(default_factory=EvalConfig)
    """Evaluation defaults."""
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    """An optional training curriculum."""
    imitation: ImitationConfig = field(default_factory=ImitationConfig)
    """Optional behaviour cloning of the in-env planner before PPO."""

    def __post_init__(self):
        _check(
            bool(_NAME.fullmatch(self.name)) and not self.name.endswith(".partial"),
            "name",
            "a plain file name (letters, digits, '.', '_', '-'; starting with a letter or digit; "
            "not ending in .partial)",
            self.name,
        )

    def to_dict(self) -> dict[str, Any]:
        """A plain dict (YAML-serializable) of the resolved config."""
        return dataclasses.asdict(self)

    def replace(self, **sections) -> ExperimentConfig:
        """A copy with whole sections replaced (e.g. ``train=...``)."""
        return dataclasses.replace(self, **sections)


_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,200}")


class _Invalid(ConfigError):
    """An invalid value, before the file it came from is known (``load_config`` adds it)."""


def _check(ok: bool, key: str, expected: str, value) -> None:
    if not ok:
        raise _Invalid(f"{key} must be {expected}, got {value!r}")


def _finite(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


# -- strict loading -------------------------------------------------------------------------
def _deep_merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict) and k != "kwargs":
            out[k] = _deep_merge(out[k], v)
        elif isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = {**out[k], **v}
        else:
            out[k] = v
    return out


def _read(path: Path, seen: tuple[Path, ...]) -> dict:
    path = path.resolve()
    if path in seen:
        raise ConfigError(f"{path}: inheritance cycle through {' -> '.join(map(str, seen))}")
    if not path.is_file():
        raise ConfigError(f"config file {path} does not exist")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a config must be a mapping, got {type(data).__name__}")
    parents = data.pop("inherit", [])
    parents = [parents] if isinstance(parents, str) else parents
    merged: dict = {}
    for parent in parents:
        if not (path.parent / parent).is_file():
            raise ConfigError(
                f"{path}: inherit: {parent} does not exist (relative to {path.parent})"
            )
        merged = _deep_merge(merged, _read(path.parent / parent, (*seen, path)))
    return _deep_merge(merged, data)


def _coerce(tp, value, key: str):
    """Check value against a type hint (int/float/bool/str/list[int]/dict), light coercion."""
    origin = typing.get_origin(tp)
    if tp is bool:
        if not isinstance(value, bool):
            raise _Invalid(f"{key} must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise _Invalid(f"{key} must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, str):  # PyYAML reads 1e-3 (no dot) as a string
            try:
                return float(value)
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _Invalid(f"{key} must be a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise _Invalid(f"{key} must be a string, got {value!r}")
        return value
    if origin is list:
        if not isinstance(value, list):
            raise _Invalid(f"{key} must be a list, got {value!r}")
        (inner,) = typing.get_args(tp)
        return [_coerce(inner, v, f"{key}[{i}]") for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, dict):
            raise _Invalid(f"{key} must be a mapping, got {value!r}")
        return dict(value)
    if isinstance(tp, types.UnionType):
        return value
    raise _Invalid(f"{key}: unsupported type {tp}")


def _build(cls, data, prefix: str):
    if not isinstance(data, dict):
        raise _Invalid(f"{prefix or 'config'} must be a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise _Invalid(f"unknown key {prefix}{unknown[0]!s} (known: {', '.join(sorted(names))})")
    kwargs = {}
    for name, value in data.items():
        tp = hints[name]
        key = f"{prefix}{name}"
        if dataclasses.is_dataclass(tp):
            kwargs[name] = _build(tp, value, f"{key}.")
        else:
            kwargs[name] = _coerce(tp, value, key)
    return cls(**kwargs)


def _check_env_kwargs(env: EnvConfig) -> None:
    import gymnasium as gym

    import rollrl  # noqa: F401  (registers the envs)

    try:
        spec = gym.spec(env.id)
    except gym.error.Error as exc:
        known = sorted(k for k in gym.registry if k.startswith("rollrl/"))
        raise _Invalid(f"env.id {env.id!r} is not registered (rollrl envs: {known})") from exc
    entry = spec.entry_point
    cls = gym.envs.registration.load_env_creator(entry) if isinstance(entry, str) else entry
    if hasattr(cls, "argument_names"):  # rollrl's rolling envs: their typed config's arguments
        params = dict.fromkeys(cls.argument_names())
    else:
        params = inspect.signature(cls).parameters
        if any(p.kind is p.VAR_KEYWORD for p in params.values()):
            return
    unknown = sorted(set(env.kwargs) - set(params))
    if unknown:
        raise _Invalid(
            f"unknown key env.kwargs.{unknown[0]} for {env.id} "
            f"(its arguments: {', '.join(k for k in params if k != 'self')})"
        )


def _check_runnable(cfg: ExperimentConfig) -> None:
    """What the dataclasses cannot see alone: the env built from its kwargs, names elsewhere."""
    from rollrl.envs import make_vec_env
    from rollrl.errors import RollrlError as _Error

    _check_env_kwargs(cfg.env)
    from rollrl.envs.vector import ENV_CLASSES, _is_rolling_env

    if _is_rolling_env(cfg.env.id) and cfg.env.id not in ENV_CLASSES:
        _check(cfg.train.n_envs <= MAX_PROCESS_ENVS, "train.n_envs",
               f"≤ {MAX_PROCESS_ENVS} for {cfg.env.id}, which has no batched form and steps each "
               "sub-env in its own worker process (e.g. 8)", cfg.train.n_envs)
    rollout = cfg.ppo.n_steps * cfg.train.n_envs
    _check(rollout > 1, "ppo.n_steps × train.n_envs",
           "> 1 (PPO normalizes advantages over a rollout)", rollout)
    try:  # the env's own config objects validate every value (a radius > 0, ...)
        venv = make_vec_env(cfg.env.id, 1, seed=0, processes=True, **cfg.env.kwargs)
    except (_Error, TypeError, ValueError) as exc:
        raise _Invalid(f"env {cfg.env.id} (env.id, env.kwargs): {exc}") from None
    try:
        if cfg.policy.asymmetric and not getattr(getattr(venv, "core", None), "critic_state",
                                                 False):
            raise _Invalid(
                f"policy.asymmetric needs an env with a critic_state field: set "
                f"env.kwargs.critic_state: true ({cfg.env.id})"
            )
        if cfg.curriculum.field and not hasattr(venv, "set_task"):
            raise _Invalid(
                f"curriculum.field {cfg.curriculum.field!r}: {cfg.env.id} has no task to "
                "schedule (only the rolling envs do)"
            )
        n_obs = venv.observation_space.shape[0]
        if cfg.train.init_from:
            _check_init_from(cfg, venv)
    finally:
        venv.close()
    if cfg.policy.asymmetric and cfg.policy.recurrent:
        raise _Invalid("policy.asymmetric with policy.recurrent: the asymmetric actor–critic is "
                       "feed-forward only (set one of them false)")
    if cfg.imitation.demo_steps:
        _check_demo_env(cfg, n_obs)
    if cfg.imitation.demo_steps and cfg.policy.recurrent:
        raise _Invalid(
            "imitation.demo_steps with policy.recurrent: imitation clones a feed-forward policy "
            "only (set policy.recurrent: false or imitation.demo_steps: 0)"
        )
    from rollrl.evaluation.contenders import CONTENDERS
    from rollrl.evaluation.suites import SUITES

    _check(cfg.eval.suite in SUITES, "eval.suite", f"one of {', '.join(SUITES)}", cfg.eval.suite)
    for i, name in enumerate(cfg.eval.compare):
        _check(name in CONTENDERS, f"eval.compare[{i}]", f"one of {', '.join(CONTENDERS)}",
               name)


def _check_init_from(cfg: ExperimentConfig, venv) -> None:
    """train.init_from is a finished run whose network and spaces are this config's."""
    from rollrl.envs import make_vec_env
    from rollrl.errors import RollrlError

    run = Path(cfg.train.init_from)
    where = f"train.init_from {cfg.train.init_from!r}"
    for name in ("config.yaml", "policy.pt"):
        if not (run / name).is_file():
            raise _Invalid(f"{where}: {run / name} does not exist (give a finished run folder, "
                           "e.g. checkpoints/plateroll-seed0; relative to the working directory)")
    try:
        theirs = config_from_dict(yaml.safe_load((run / "config.yaml").read_text()),
                                  source=str(run / "config.yaml"))
    except (ConfigError, yaml.YAMLError) as exc:
        raise _Invalid(f"{where}: its config.yaml is unreadable ({exc})") from None
    if theirs.policy != cfg.policy:
        raise _Invalid(f"{where}: its policy {theirs.policy} is not this config's {cfg.policy} "
                       "(the weights would not fit)")
    if theirs.train.normalize_observations != cfg.train.normalize_observations:
        raise _Invalid(f"{where}: train.normalize_observations is "
                       f"{theirs.train.normalize_observations} there, "
                       f"{cfg.train.normalize_observations} here")
    try:
        source = make_vec_env(theirs.env.id, 1, seed=0, processes=True,
                              config=theirs.env.config)
    except (RollrlError, TypeError, ValueError) as exc:
        raise _Invalid(f"{where}: its env does not build ({exc})") from None
    try:
        for what in ("observation", "action"):
            a, b = (getattr(v, f"{what}_space").shape for v in (venv, source))
            if a != b:
                raise _Invalid(f"{where}: its {what} space has shape {b}, {cfg.env.id} with "
                               f"env.kwargs has {a}")
    finally:
        source.close()


def demo_env_kwargs(cfg: ExperimentConfig) -> dict[str, Any]:
    """The env arguments of the imitation demonstrations.

    ``env.kwargs`` with ``imitation.env`` over them, the demonstrating planner and no residual.
    """
    return {**cfg.env.kwargs, **cfg.imitation.env, "planner": dict(cfg.imitation.planner),
            "residual": False}


def _check_demo_env(cfg: ExperimentConfig, n_plain: int) -> None:
    """The demonstrations' env builds and observes the training env's n_plain entries + a*."""
    from rollrl.envs import make_vec_env
    from rollrl.errors import RollrlError as _Error

    for key in ("planner", "residual"):
        if key in cfg.imitation.env:
            raise _Invalid(f"imitation.env.{key}: set by the imitation itself (use "
                           "imitation.planner), remove it from imitation.env")
    try:
        demo = make_vec_env(cfg.env.id, 1, seed=0, **demo_env_kwargs(cfg))
    except (_Error, TypeError, ValueError) as exc:
        raise _Invalid(f"imitation.env / imitation.planner ({cfg.env.id}): {exc}") from None
    n_demo = demo.observation_space.shape[0]
    demo.close()
    if n_demo != n_plain + 2:
        raise _Invalid(
            f"imitation.env {cfg.imitation.env!r} changes the observation ({n_plain} entries "
            f"in training, {n_demo - 2} in the demonstrations): keep the observed fields alike"
        )


def validate_config(cfg: ExperimentConfig, *, source: str = "config") -> ExperimentConfig:
    """Check that a config can run: its env builds from its kwargs, its names exist.

    ``load_config`` does this; :func:`~rollrl.training.train` does it again before it makes
    a run folder (for configs built in code).  Returns ``cfg``.

    Raises:
        ConfigError: naming the offending key and ``source``.
    """
    try:
        _check_runnable(cfg)
    except _Invalid as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return cfg


def with_overrides(
    cfg: ExperimentConfig, *, seed: int | None = None, total_timesteps: int | None = None
) -> ExperimentConfig:
    """``cfg`` with ``train.seed`` / ``train.total_timesteps`` replaced (None: kept).

    Raises:
        ConfigError: an invalid value, naming the command-line flag (``--seed 0 … 2³²−1``,
            ``--timesteps ≥ 1``).
    """
    t = cfg.train
    for flag, value in (("--seed", seed), ("--timesteps", total_timesteps)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int)):
            raise ConfigError(f"{flag} must be an integer, got {value!r}")
    try:
        t = dataclasses.replace(
            t,
            seed=t.seed if seed is None else seed,
            total_timesteps=t.total_timesteps if total_timesteps is None else total_timesteps,
        )
    except _Invalid as exc:
        flag = "--seed" if "train.seed" in str(exc) else "--timesteps"
        raise ConfigError(f"{flag}: {exc}") from None
    return cfg.replace(train=t)


def load_config(path: str | Path, *, check_env: bool = True) -> ExperimentConfig:
    """Load, merge (``inherit``) and validate a YAML experiment config.

    With ``check_env`` (the default) the config is also checked to run
    (:func:`validate_config`: the env is built once from its kwargs, the suite and contender
    names exist), so a bad value stops here, before any run folder exists.

    Raises:
        ConfigError: naming the offending key and the file.
    """
    path = Path(path)
    data = _read(path, ())
    try:
        cfg = _build(ExperimentConfig, data, "")
        if check_env:
            _check_runnable(cfg)
    except _Invalid as exc:
        raise ConfigError(f"{path}: {exc}") from None
    except TypeError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return cfg


def config_from_dict(data: dict, *, source: str = "<dict>") -> ExperimentConfig:
    """Validate a config given as a dict (e.g. a run folder's resolved config)."""
    try:
        return _build(ExperimentConfig, data, "")
    except _Invalid as exc:
        raise ConfigError(f"{source}: {exc}") from None
