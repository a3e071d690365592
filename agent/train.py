"""SAC and TD3 training with the paper's appendix settings as defaults, on one of two learner backends.

Backends (``--backend``, ``TrainConfig.backend``; see ``agent/learners.py``): ``sb3`` (stable-baselines3,
PyTorch; the default) or ``sbx`` (sbx-rl, JAX with jit-compiled updates: the same SAC/TD3, faster
per gradient step on a CPU, ``bench/learner_speed.py``). sbx also offers TQC and CrossQ (``--algo tqc|crossq``).
Every backend and algorithm gets the same settings below; the run folder is the same for all of them.

The settings are the case study's (:mod:`agent.cases`, chosen from the env id): every one a ``TrainConfig``
leaves ``None`` is filled in from the case when the config is made, so ``run.json`` records the values the run
used and a resumed run keeps them.

Case A (block stacking), every algorithm: Adam, learning rate 3e-4 for every network, [256, 256] ReLU,
discount 0.99, batch 256, tau 0.005, 20 drops a play.
SAC: 1 gradient step per action, an update every 200 actions (automatic entropy tuning).
TD3: 0.625 gradient steps per action, i.e. 500 gradient steps every 800 actions.

Case B (3D printing): Adam 3e-4, [432, 360] ReLU, 30 prints a play, 1 gradient step per action and an update
every 600 actions for both. TD3: discount 0.99, batch 256, tau 0.005 (the paper gives no tau for case B).
SAC with permission to seed (the scene config's ``seed_on_table``, true by default): discount 0.9, batch 128,
tau 0.05; without: 0.99, 256, 0.005.

Both cases, TD3: policy delay 2, target noise 0.2/0.5 (SB3's and sbx's TD3 defaults, passed explicitly) and
Gaussian exploration noise 0.1.
TQC (sbx): SAC's schedule and settings, 2 critics of 25 quantiles, the top 2 per critic dropped (TQC's paper).
CrossQ (sbx): SAC's schedule, learning rate, net and entropy tuning; no target networks (so no tau), batch
normalisation in actor and critic, Adam beta1 0.5 and an actor update every 3 critic updates (sbx's CrossQ
defaults). sbx's CrossQ would widen the critic to [1024, 1024]; here it keeps the case's net like the others.

"Actions between updates" counts actions over all sessions: with ``n_envs`` sessions SB3 steps them
together, so ``train_freq`` is e.g. ``200 // n_envs`` (SAC) / ``800 // n_envs`` (TD3) vector steps in case A.

A run lives in one folder: ``run.json`` (its settings, the backend included), ``plays.csv`` (one row per play,
the case's columns), ``logs/segment_<k>/`` (SB3 CSV + TensorBoard, one segment per start or resume),
``checkpoint/`` (``model.zip``, ``replay_buffer.pkl``, ``state.json``; written every K plays and at the end).
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np
import torch
from gymnasium import spaces as gym_spaces
from stable_baselines3 import SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import configure
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from agent import cases, learners
from agent.cluster.errors import NoClusterCapacity
from agent.demos import Episodes, fill_goal_buffer, is_episodes_file
from agent.logs import PlayCallback, truncate_plays
from agent.precollect import Transitions, fill_replay_buffer
from agent.vec import make_vec_env
from services.credentials import token_from_environment, without_secrets

logger = logging.getLogger(__name__)

Algo = Literal["sac", "td3", "tqc", "crossq"]
#: the sb3 classes (kept for callers of the one-backend days); ``learners.algo_class`` covers every backend
ALGOS: dict[str, type[OffPolicyAlgorithm]] = {"sac": SAC, "td3": TD3}


@dataclass
class TrainConfig:
    algo: Algo = "sac"
    #: ``sb3`` (stable-baselines3, PyTorch) or ``sbx`` (sbx-rl, JAX); a run.json without it is an sb3 run
    backend: learners.Backend = "sb3"
    run_dir: str = "runs/sac"
    #: the env id; its case study (:func:`agent.cases.case_of`) gives the settings left ``None`` below
    env_id: str = "deepbuilder/BlockStackingLocal-v0"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    n_envs: int = 1
    #: total plays (episodes of ``drops_per_play`` actions) of this run, counting plays before a resume
    plays: int = 3000
    #: actions per play (the case's: 20 drops in A, 30 prints in B; or the env kwarg max_drops / max_actions);
    #: sizes the replay buffer and the last round of ``learn``
    drops_per_play: int | None = None
    seed: int = 0
    session: str = "train"
    #: a pre-collected buffer (.npz from ``deepbuilder precollect``: random transitions, or with ``--planner`` a
    #: goal env's planned episodes, :mod:`agent.demos`) loaded before the first update
    buffer: str | None = None
    buffer_size: int | None = None
    learning_starts: int | None = None
    checkpoint_every: int = 50
    save_buffer: bool = True
    # the paper's appendix, per case study (agent.cases): None = the case's value, filled in by __post_init__
    learning_rate: float | None = None
    net_arch: list[int] | None = None
    gamma: float | None = None
    batch_size: int | None = None
    tau: float | None = None
    sac_actions_per_update: int | None = None
    sac_gradient_steps_per_action: float | None = None
    td3_actions_per_update: int | None = None
    td3_gradient_steps_per_update: int | None = None
    #: SAC's (and TQC's, CrossQ's) entropy coefficient: "auto" (SB3's default, learned from 1.0 towards the target
    #: entropy), "auto_0.1" (learned, from 0.1) or a fixed number as text ("0.05")
    sac_ent_coef: str = "auto"
    #: the entropy a learned coefficient aims at, per action dimension (None: SB3's -1 per dimension, the paper's).
    #: A placing task needs a narrower policy than -1 nat per dimension leaves it: under that sampling noise a stack
    #: or a column on a block collapses, and the learner drifts toward what survives its own noise
    #: (bench/case_a_noise.py)
    sac_target_entropy_per_dim: float | None = None
    #: SAC (sbx): the actor's pre-tanh mean penalised by this times mean(mu^2) in its loss (0: none, SB3's and sbx's;
    #: Haarnoja et al.'s code: 1e-3), so that a mean driven past the action box's bound, where tanh's gradient
    #: vanishes, is pulled back (agent.mean_reg)
    sac_mean_reg: float = 0.0
    #: SAC (sbx): the critic also given ``action[a] - obs[o]`` and its norm for these ``[o, a]`` index pairs
    #: (agent.critic_features; ``[]``: the plain critic), e.g. the drop's x, y against the observed tip's
    sac_critic_relative: list[list[int]] = field(default_factory=list)
    #: SAC (sbx): the actor's pre-tanh mean of action ``a`` offset by ``atanh(obs[o])`` for these ``[o, a]`` pairs
    #: (agent.critic_features; ``[]``: the plain actor), e.g. the drop aimed relative to the observed tip
    sac_actor_relative: list[list[int]] = field(default_factory=list)
    #: SAC (sbx) with ``sac_mean_reg`` and ``sac_actor_relative``: penalise the actor's offset from its anchor rather
    #: than its anchored mean (agent.mean_reg; False: the mean, as the runs before it)
    sac_mean_reg_offset: bool = False
    #: SAC (sbx): layer normalisation after each hidden layer of the critic (sbx's ``layer_norm``; Ball et al.'s RLPD
    #: and Nauman et al.'s BRO keep a critic's values from drifting with it); False: none, sbx's default
    sac_critic_layer_norm: bool = False
    #: the critic's targets over this many steps of the play (SB3's / sbx's ``n_steps``, the ``NStepReplayBuffer``:
    #: r_t + g r_t+1 + ... + g^(n-1) r_t+n-1 + g^n Q, cut at the play's end); 1: the one-step target. Not with a goal
    #: env's Dict observation (HER)
    n_step: int = 1
    #: SAC / TD3 / TQC: critics whose least value is the target and the actor's objective (sbx's and SB3's
    #: ``n_critics``); 2: their default, the twin critics
    n_critics: int = 2
    td3_action_noise: float = 0.1
    td3_policy_delay: int = 2
    td3_target_policy_noise: float = 0.2
    td3_target_noise_clip: float = 0.5
    # the algorithms the paper did not have (sbx); both on SAC's schedule
    tqc_n_quantiles: int = 25
    tqc_top_quantiles_to_drop_per_net: int = 2
    crossq_policy_delay: int = 3
    torch_threads: int = 1
    device: str = "cpu"
    progress_bar: bool = True
    log_interval: int = 4
    #: ``None``: the sessions on ``env_kwargs``' manager; else a Ray cluster's managers (``agent.cli.cluster``)
    cluster: dict[str, Any] | None = None
    #: Hindsight Experience Replay (SB3's ``HerReplayBuffer``; a goal env: ``deepbuilder/PrintingGoal*`` or
    #: ``deepbuilder/BlockStackingGoal*``): goals relabelled per stored transition, chosen by ``her_strategy``
    #: (future, final, episode)
    her: bool = False
    her_n_sampled_goal: int = 4
    her_strategy: str = "future"
    #: a printing goal env's learner (SB3 SAC/TD3) reading the goal maps where it acts (agent.goal_features): the
    #: lack's centroid for actor and critic, the lack at the action's x, y for the critic
    goal_features: bool = False
    #: with goal_features: the actor and the critic get the lack cell by cell too (agent.goal_features)
    goal_lack_map: bool = False
    #: with goal_features, SAC: the actor's x, y anchored at the lack's centroid, acting in the goal's frame
    #: (agent.goal_anchor)
    goal_anchor: bool = False
    #: SAC (sb3) with ``buffer`` a goal env's planned episodes: the actor also clones them where its critic rates
    #: them above its own action, by this coefficient (agent.demo_bc; 0: SAC's loss alone)
    demo_bc: float = 0.0

    def __post_init__(self) -> None:
        defaults = self.case.defaults(self.algo, self.env_kwargs)
        for name in cases.SETTINGS:
            if getattr(self, name) is None:
                setattr(self, name, defaults[name])

    @property
    def case(self) -> cases.Case:
        return cases.case_of(self.env_id)

    def setting(self, name: str) -> Any:
        """A case setting, never ``None`` after ``__post_init__``."""
        value = getattr(self, name)
        if value is None:
            raise ValueError(f"expected {name} to be set (TrainConfig fills it in from the case), got None")
        return value

    def save(self, path: Path) -> None:
        """run.json, without credentials (the token stays in the environment: :meth:`load` reads it again)."""
        path.write_text(json.dumps(without_secrets(asdict(self)), indent=2))

    @classmethod
    def load(cls, path: Path) -> TrainConfig:
        """A run.json; settings it lacks (a run of an older version) are the case's. The run is the folder that
        holds it: a copied or moved run trains into its own folder, whatever run_dir its run.json recorded."""
        cfg = cls(**{**json.loads(path.read_text()), "run_dir": str(path.parent)})
        cfg.env_kwargs = token_from_environment(cfg.env_kwargs)  # run.json holds no token (issue 33)
        return cfg


def _schedule(cfg: TrainConfig) -> tuple[int, int]:
    """(train_freq in vector steps, gradient steps per update) from the per-action figures."""
    if cfg.algo != "td3":  # SAC, and TQC and CrossQ on SAC's schedule
        freq = max(1, int(cfg.setting("sac_actions_per_update")) // cfg.n_envs)
        grad = max(1, round(freq * cfg.n_envs * float(cfg.setting("sac_gradient_steps_per_action"))))
    else:
        freq = max(1, int(cfg.setting("td3_actions_per_update")) // cfg.n_envs)
        grad = int(cfg.setting("td3_gradient_steps_per_update"))
    return freq, grad


def build_model(cfg: TrainConfig, venv: Any, pre_transitions: int = 0) -> OffPolicyAlgorithm:
    learners.check(cfg.backend, cfg.algo)
    freq, grad = _schedule(cfg)
    per_play = int(cfg.setting("drops_per_play"))
    size = cfg.buffer_size or min(1_000_000, max(10_000, pre_transitions + cfg.plays * per_play + 1000))
    starts = cfg.learning_starts if cfg.learning_starts is not None else (0 if pre_transitions else 100)
    common: dict[str, Any] = {
        "learning_rate": float(cfg.setting("learning_rate")),
        "buffer_size": size,
        "learning_starts": starts,
        "batch_size": int(cfg.setting("batch_size")),
        "tau": float(cfg.setting("tau")),
        "gamma": float(cfg.setting("gamma")),
        "train_freq": (freq, "step"),
        "gradient_steps": grad,
        "policy_kwargs": {"net_arch": list(cfg.setting("net_arch")), "activation_fn": learners.relu(cfg.backend)},
        "seed": cfg.seed,
        "device": cfg.device,
        "verbose": 0,
    }
    cls = _algo_class(cfg)
    if cfg.demo_bc:
        common["demo_bc"] = cfg.demo_bc
    common["policy_kwargs"].update(_relative_kwargs(cfg, venv))
    if cfg.sac_critic_layer_norm:
        learners.check_critic_layer_norm(cfg.backend, cfg.algo)
        common["policy_kwargs"]["layer_norm"] = True
    if cfg.n_critics != 2:
        learners.check_n_critics(cfg.n_critics, cfg.algo)
        common["policy_kwargs"]["n_critics"] = cfg.n_critics
    policy: Any = "MlpPolicy"
    if isinstance(venv.observation_space, gym_spaces.Dict):  # a goal env: observation and goals side by side
        policy = "MultiInputPolicy"
    if cfg.goal_features:
        policy = _goal_policy(cfg, venv, common["policy_kwargs"])
    if cfg.her:
        if not isinstance(venv.observation_space, gym_spaces.Dict):
            raise ValueError(f"expected a goal env (Dict observation with achieved_goal and desired_goal, e.g. "
                             f"deepbuilder/PrintingGoalLocal-v0) with her, got {cfg.env_id}")
        from stable_baselines3 import HerReplayBuffer

        common["replay_buffer_class"] = HerReplayBuffer
        common["replay_buffer_kwargs"] = {"n_sampled_goal": cfg.her_n_sampled_goal,
                                          "goal_selection_strategy": cfg.her_strategy}
    if cfg.n_step != 1:
        learners.check_n_step(cfg.n_step, isinstance(venv.observation_space, gym_spaces.Dict))
        common["n_steps"] = cfg.n_step
    if cfg.sac_target_entropy_per_dim is not None and cfg.algo != "td3":
        common["target_entropy"] = cfg.sac_target_entropy_per_dim * int(np.prod(venv.action_space.shape))
    if cfg.algo == "sac":
        return cls(policy, venv, ent_coef=_ent_coef(cfg.sac_ent_coef), **common)
    if cfg.algo == "td3":
        n = int(np.prod(venv.action_space.shape))  # 6 joints in case A, 7 values in case B
        noise = NormalActionNoise(np.zeros(n), cfg.td3_action_noise * np.ones(n))
        return cls(
            policy,
            venv,
            action_noise=noise,
            policy_delay=cfg.td3_policy_delay,
            target_policy_noise=cfg.td3_target_policy_noise,
            target_noise_clip=cfg.td3_target_noise_clip,
            **common,
        )
    if cfg.algo == "tqc":
        common["policy_kwargs"]["n_quantiles"] = cfg.tqc_n_quantiles
        return cls(
            policy,
            venv,
            ent_coef=_ent_coef(cfg.sac_ent_coef),
            top_quantiles_to_drop_per_net=cfg.tqc_top_quantiles_to_drop_per_net,
            **common,
        )
    # CrossQ: no target networks, hence no tau
    del common["tau"]
    return cls(policy, venv, ent_coef=_ent_coef(cfg.sac_ent_coef), policy_delay=cfg.crossq_policy_delay,
               **common)


def _relative_kwargs(cfg: TrainConfig, venv: Any) -> dict[str, Any]:
    """The ``policy_kwargs`` of the relative critic and actor (sbx SAC, :mod:`agent.critic_features`) that ``cfg``
    asks for, their pairs checked against the env's spaces (a ValueError)."""
    out: dict[str, Any] = {}
    for what, pairs in (("critic", cfg.sac_critic_relative), ("actor", cfg.sac_actor_relative)):
        if not pairs:
            continue
        if not isinstance(venv.observation_space, gym_spaces.Box):
            raise ValueError(f"expected a flat (Box) observation for the relative {what}, got "
                             f"{type(venv.observation_space).__name__} ({cfg.env_id})")
        check = learners.check_critic_pairs if what == "critic" else learners.check_actor_pairs
        check(cfg.backend, cfg.algo, pairs, int(np.prod(venv.observation_space.shape)),
              int(np.prod(venv.action_space.shape)))
        from agent import critic_features

        out.update(critic_features.policy_kwargs(pairs) if what == "critic" else
                   critic_features.actor_policy_kwargs(pairs))
    return out


def _algo_class(cfg: TrainConfig) -> Any:
    """The learner's class: :func:`agent.learners.algo_class`, or SAC with the demonstrations' cloning term
    (:class:`agent.demo_bc.DemoBCSAC`) where ``demo_bc`` asks for it (sb3 SAC and a buffer of planned episodes,
    else a ValueError)."""
    if not cfg.demo_bc:
        return learners.algo_class(cfg.backend, cfg.algo, cfg.sac_mean_reg,
                                   cfg.sac_actor_relative if cfg.sac_mean_reg_offset else ())
    learners.check_demo_bc(cfg.backend, cfg.algo, cfg.demo_bc, cfg.buffer)
    from agent.demo_bc import DemoBCSAC

    return DemoBCSAC


def _goal_policy(cfg: TrainConfig, venv: Any, policy_kwargs: dict[str, Any]) -> Any:
    """The goal-features policy class for ``cfg`` (its kwargs put into ``policy_kwargs``); a ValueError for a
    learner or an env it does not fit."""
    learners.check_goal_features(cfg.backend, cfg.algo, cfg.env_id)
    from agent import goal_features

    cells = np.asarray(venv.env_method("goal_cells", indices=[0])[0], dtype=np.float64)
    spacing = float(np.min(np.abs(np.diff(np.unique(cells[:, 0]))))) if len(cells) > 1 else 1.0
    cls, extra = goal_features.policy(cfg.algo, cells.tolist(), sigma=spacing, lack_map=cfg.goal_lack_map,
                                       anchor=cfg.goal_anchor)
    policy_kwargs.update(extra)
    return cls


def _ent_coef(value: str) -> str | float:
    """SB3's ``ent_coef`` from :attr:`TrainConfig.sac_ent_coef`: "auto" / "auto_<init>" as they are, else a number."""
    if value == "auto" or value.startswith("auto_"):
        return value
    try:
        coef = float(value)
    except ValueError:
        raise ValueError(f"expected an entropy coefficient 'auto', 'auto_<init>' or a number, got {value!r}") from None
    if not coef > 0:
        raise ValueError(f"expected a positive entropy coefficient, got {value!r}")
    return coef


def _next_segment(run_dir: Path) -> Path:
    logs = run_dir / "logs"
    k = len(list(logs.glob("segment_*"))) if logs.exists() else 0
    return logs / f"segment_{k}"


def train(cfg: TrainConfig, resume: bool = False, callbacks: list[BaseCallback] | None = None) -> dict[str, Any]:
    """Train (or resume) the run in ``cfg.run_dir`` until it has ``cfg.plays`` plays; returns a summary.

    ``callbacks`` are extra SB3 callbacks run after the play logger (e.g. an evaluation schedule)."""
    learners.check(cfg.backend, cfg.algo)  # before any session is opened
    torch.set_num_threads(cfg.torch_threads)
    # a Ctrl-C that lands inside one of SB3's ``torch.no_grad()`` blocks can leave grad mode off in this process
    # (seen once in ~500 in-process interrupts): a later train() in the same process (a notebook) would then fail
    torch.set_grad_enabled(True)
    run_dir = Path(cfg.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    ckpt = run_dir / "checkpoint"
    start_play = 0
    if resume:
        if not (ckpt / "model.zip").exists():
            raise FileNotFoundError(f"expected a checkpoint in {ckpt}, found none")
        start_play = int(json.loads((ckpt / "state.json").read_text())["plays"])
        if start_play >= cfg.plays:
            return {"run_dir": str(run_dir), "plays": start_play, "budget_reached": True}
        dropped = truncate_plays(run_dir / "plays.csv", start_play)
        if dropped:
            logger.info("plays.csv: %d plays after the checkpoint (play %d) are trained again", dropped, start_play)
    elif (ckpt / "model.zip").exists():
        raise FileExistsError(f"expected a folder without a checkpoint for a new run, got one in {ckpt}: resume it "
                              "or choose another run folder")
    elif dropped := truncate_plays(run_dir / "plays.csv", 0):
        # a run stopped before its first checkpoint: it starts again from nothing, and so does its log
        logger.info("plays.csv: %d plays of a run stopped before its first checkpoint are trained again", dropped)
    venv: VecEnv
    if cfg.cluster:
        from agent.cluster.vec import make_cluster_vec_env

        venv = make_cluster_vec_env(cfg.env_id, cfg.n_envs, cfg.env_kwargs, session=cfg.session, seed=cfg.seed,
                                    **cfg.cluster)
    else:
        venv = make_vec_env(cfg.env_id, cfg.n_envs, cfg.env_kwargs, session=cfg.session, seed=cfg.seed)
    try:
        if resume:
            cls = _algo_class(cfg)
            model = cls.load(ckpt / "model.zip", env=venv, device=cfg.device)
            if (ckpt / "replay_buffer.pkl").exists():  # a HerReplayBuffer takes the env back here (SB3)
                model.load_replay_buffer(ckpt / "replay_buffer.pkl")
            if cfg.demo_bc:  # the demonstrations are not saved with the model
                assert cfg.buffer is not None
                model.set_demos(Episodes.load(cfg.buffer))
            logger.info("resuming %s at play %d (%d actions)", run_dir, start_play, model.num_timesteps)
        else:
            data: Transitions | Episodes | None = None
            if cfg.buffer:  # a goal env's episodes (the planner's plays) or flat random transitions
                data = Episodes.load(cfg.buffer) if is_episodes_file(cfg.buffer) else Transitions.load(cfg.buffer)
            model = build_model(cfg, venv, pre_transitions=len(data) if data is not None else 0)
            if data is not None:
                assert model.replay_buffer is not None
                if isinstance(data, Episodes):
                    added = fill_goal_buffer(model.replay_buffer, data)
                    if cfg.demo_bc:
                        cast(Any, model).set_demos(data)  # a DemoBCSAC (_algo_class)
                else:
                    added = fill_replay_buffer(model.replay_buffer, data)
                logger.info("loaded %d pre-collected transitions from %s", added, cfg.buffer)
        cfg.save(run_dir / "run.json")
        model.set_logger(configure(str(_next_segment(run_dir)), ["csv", "tensorboard"]))
        callback = PlayCallback(
            run_dir,
            case=cfg.case,
            start_play=start_play,
            checkpoint_every=cfg.checkpoint_every,
            save_buffer=cfg.save_buffer,
            stop_at_play=cfg.plays,
            progress=cfg.progress_bar,
        )
        callbacks_all = CallbackList([callback, *(callbacks or [])])
        interrupted = False
        stopped: str | None = None
        try:
            # the callback stops at exactly ``cfg.plays`` plays; a play abandoned after a worker fault is
            # shorter than ``drops_per_play``, so learn again for what is left until the budget is reached
            while callback.plays < cfg.plays:
                remaining = cfg.plays - callback.plays
                steps = math.ceil(remaining / cfg.n_envs) * cfg.n_envs * int(cfg.setting("drops_per_play"))
                before = model.num_timesteps
                model.learn(
                    total_timesteps=steps,
                    callback=callbacks_all,
                    log_interval=cfg.log_interval,
                    reset_num_timesteps=not resume and before == 0,
                    progress_bar=False,  # the play logger's bar counts plays
                )
                if model.num_timesteps == before:
                    break
        except KeyboardInterrupt:
            # Ctrl-C: keep what was learned; a resume continues from exactly here
            interrupted = True
            callback.save_checkpoint()
        except NoClusterCapacity as exc:
            # a node lost and no other with a free slot: keep what was learned; a resume goes on from here
            stopped = str(exc)
            logger.error("%s: stopping with a checkpoint at play %d", exc, callback.plays)
            callback.save_checkpoint()
        finally:
            callback.close()
        out = {"run_dir": str(run_dir), "plays": callback.plays, "timesteps": int(model.num_timesteps)}
        if interrupted:
            out["interrupted"] = True
        if stopped is not None:
            out["stopped"] = stopped
        return out
    finally:
        venv.close()
