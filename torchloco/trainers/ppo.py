"""PPO trainer for the blind, lookahead and student stages: ``run(cfg) -> dict``.

    python recipes/train.py +stage=blind                      # pi_blind with mu and delta
    python recipes/train.py +stage=lookahead train.init_from=runs/blind/.../checkpoints/ckpt_X.pt
    python recipes/train.py +stage=lookahead train.init_from=pretrained:blind_stairs env.action_scale=[0.45,0.8,0.8]
    python recipes/train.py +stage=student train.init_from=pretrained:blind_stairs_g0 env.action_scale=[0.45,0.8,0.8]
    python recipes/train.py +stage=blind train.resume=PATH    # continue a run
    python recipes/train.py +stage=blind train.collector=ray  # remote collectors on Ray (docs/cluster.md)

One iteration: collect ``num_envs x steps_per_env`` frames (batch ``[*B, T]``) from the collection
``train.collector`` (:mod:`~torchloco.trainers.collection`: a local ``Collector``, or Ray collectors),
GAE (time last), ``epochs x minibatches`` clipped-PPO steps on the flattened batch (grad-norm
clipping, LR schedule, std floor), then update the observation normalisers from
the batch (after the epochs, so that log-probabilities of a batch are always computed with the
statistics that sampled it), push the weights to the collectors, advance the curriculum, log, checkpoint,
stop when a budget is spent (:mod:`~torchloco.trainers.budget`). The imitation term's reference policy
is :mod:`~torchloco.trainers.imitation_reference`'s.

Config (``conf/stage/{blind,lookahead,student}.yaml`` + ``conf/model``, ``conf/algo``, ``conf/env``):
``seed``, ``device`` (``auto``: CUDA if present, else CPU), ``run_dir``, ``stage``, ``model.*``,
``algo.*`` (:class:`~torchloco.objectives.ppo.PPOConfig`), ``env.*`` (passed to ``make_env``),
``train.*`` (:class:`TrainConfig`).

Environment contract (``train.env_module``, default ``torchloco.envs.make``): ``make_env(cfg.env,
device=, num_workers=, seed=)``, ``curriculum_update(env, frames)``, ``curriculum_state(env)``,
``load_curriculum_state(env, state)``; for ``train.reward_schedule``, ``set_reward_scales(env, scales)``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
import warnings
from pathlib import Path
from typing import Any, Callable

import torch
from tensordict import TensorDictBase

from torchloco.checkpoint import (
    FORMAT,
    VERSION,
    CheckpointError,
    check_actuation,
    checkpoint_name,
    load_checkpoint,
    prune,
    rng_state,
    save_checkpoint,
    set_rng_state,
)
from torchloco.configutil import cfg_get, resolve_device, resolve_workers, to_container
from torchloco.envs.config import actuation_of, commands_of, joint_action_scale
from torchloco.modules import make_models, model_config
from torchloco.modules.factory import resolve_action_std
from torchloco.objectives.ppo import PPOConfig, ppo_config
from torchloco.trainers import interrupt, progress, run_export
from torchloco.trainers.budget import Budget, RunClock, prior_training_seconds
from torchloco.trainers.collection import EnvFns, check_env_against_models, make_collection
from torchloco.trainers.env_resume import plan_env_resume, robots_state
from torchloco.trainers.imitation_reference import ImitationReference
from torchloco.trainers.loggers import log_scalars, make_loggers
from torchloco.trainers.blind_start import (
    check_blind_actor_fits,
    load_blind_policy,
    start_from_blind,
    takes_actor,
    taken,
)
from torchloco.trainers.ppo_config import TrainConfig, seed_everything, train_config
from torchloco.trainers.student_start import check_student_env, loss_policy, student_start, student_models
from torchloco.trainers.ppo_update import PPOUpdate
from torchloco.trainers.progress import EpisodeTracker, batch_metrics, curriculum_metrics, format_progress
from torchloco.trainers.ray_collection import CollectorLost
from torchloco.trainers.reward_schedule import RewardScheduler, parse_reward_schedule
from torchloco.trainers.teacher import Teacher

__all__ = [
    "EnvFns",
    "PPOTrainer",
    "TrainConfig",
    "check_blind_actor_fits",
    "check_env_against_models",
    "curriculum_metrics",
    "load_blind_policy",
    "prior_training_seconds",
    "run",
    "seed_everything",
    "train_config",
]

STAGES = ("blind", "lookahead", "student")


def _model_cfg_dict(cfg: Any) -> dict:
    return dataclasses.asdict(model_config(cfg_get(cfg, "model")))


class PPOTrainer:
    """Blind / lookahead PPO training; ``train()`` runs to the frame or time budget.

    Args:
        cfg: the composed config (see the module docstring).
        env_fns: the env contract; default: imported from ``cfg.train.env_module``.
        log_fn: where progress lines go (default ``print``).
    """

    def __init__(self, cfg: Any, env_fns: EnvFns | None = None, log_fn: Callable[[str], None] = print) -> None:
        self.cfg = cfg
        self.log_fn = log_fn
        self.stage = str(cfg_get(cfg, "stage", "blind"))
        if self.stage not in STAGES:
            raise ValueError(f"PPOTrainer: stage {self.stage!r}; expected one of {STAGES}")
        self.train_cfg = train_config(cfg_get(cfg, "train"))
        self.algo: PPOConfig = ppo_config(cfg_get(cfg, "algo"))
        self.model_cfg = _model_cfg_dict(cfg)
        # Read every checkpoint named by the config before anything is built or written:
        # a bad path fails here with a clear error and leaves the disk untouched.
        tc = self.train_cfg
        self._resume = load_checkpoint(tc.resume, stage=self.stage) if tc.resume else None
        # the screen's settings too: bad ones fail now, not after training
        self._select = run_export.export_selection(cfg_get(cfg, "select"), tc)
        self.clock = RunClock(prior_training_seconds(self._resume, tc))
        self._init: Teacher | None = None  # the blind policy a fresh run starts from (train.init_from)
        self._init_record = self._resume.get("init_from") if self._resume is not None else None
        """What the run was started from (kept in its checkpoints)."""
        if self.stage == "lookahead" and self._resume is None and not tc.init_from:
            raise ValueError(
                "the lookahead stage needs the blind stage's encoders: set train.init_from=PATH/to/blind/ckpt.pt "
                "(a blind checkpoint, its export or pretrained:NAME)"
            )
        self._student = student_start(self.stage, self.algo, self._resume, tc)  # a student run's policy, else None
        if self._student is not None:
            self.model_cfg = dict(self._student.model_cfg)  # the start's networks, whatever model.* says
        elif tc.init_from and self._resume is None:
            self._init = load_blind_policy(tc.init_from)
            if takes_actor(self.stage, tc):
                check_blind_actor_fits(self._init, self.model_cfg, tc.init_from, self.stage == "lookahead")
        self.imitation = ImitationReference(self.algo, cfg, self._init)

        self.device = resolve_device(cfg_get(cfg, "device", "auto"))
        self.num_workers = resolve_workers(tc.num_workers, self.device, "train.num_workers")
        self.seed = int(cfg_get(cfg, "seed", 0) or 0)
        self.run_dir = Path(
            str(cfg_get(cfg, "run_dir", None) or f"runs/{self.stage}/{time.strftime('%Y-%m-%d_%H-%M-%S')}")
        )
        start_iter = int(self._resume["iteration"]) if self._resume else 0
        seed_everything(self.seed + start_iter)

        # environment (seed offset by the iteration so that robots started afresh do not replay the same episodes)
        self.actuation = actuation_of(cfg_get(cfg, "env"))
        self.commands = commands_of(cfg_get(cfg, "env"))  # recorded so that an evaluation can compare its own
        # exploration noise in radians, whatever the action scale (ModelConfig.std_reference_scale)
        joint_scale = joint_action_scale(self.actuation["action_scale"], model_config(self.model_cfg).action_dim)
        self.model_cfg = resolve_action_std(self.model_cfg, joint_scale)
        for what, st in (("resume_from", self._resume), ("algo.imitation.reference", self.imitation.checkpoint)):
            check_actuation(st, self.actuation, what)
        if self._init is not None and takes_actor(self.stage, tc):  # its actions must mean the same joint targets here
            check_actuation({"actuation": self._init.actuation}, self.actuation, f"train.init_from={tc.init_from!r}")
        if self._student is not None and self._resume is None:
            check_actuation({"actuation": self._student.actuation}, self.actuation, f"train.init_from={tc.init_from!r}")
        # robots restored from the checkpoint need the env built with the seed they were saved with
        self._env_resume, resume_line = plan_env_resume(
            self._resume, tc.collector, env_fns, tc.env_module, cfg_get(cfg, "env"), self.device, self.num_workers
        )
        self.collection = make_collection(
            tc.collector,
            env_fns=env_fns,
            env_module=tc.env_module,
            env_cfg=cfg_get(cfg, "env"),
            device=self.device,
            num_workers=self.num_workers,
            seed=int(self._env_resume["env"]["seed"]) if self._env_resume else self.seed + start_iter,
            ray_cfg=tc.ray,
            log_fn=log_fn,
        )
        self.env = self.collection.env  # None with remote collectors: their envs live in their processes
        if self._student is not None:
            self.models = student_models(self._student)
        else:
            self.models = make_models(self.model_cfg, lookahead=self.stage == "lookahead")
        self.models.policy.to(self.device)
        self.models.value.to(self.device)
        self.collection.open(self.models.policy, int(self.algo.steps_per_env))
        check_env_against_models(self.collection, self.models, self.model_cfg)
        if self._student is not None:
            self._init_record = check_student_env(self.collection, self._student, self._init_record, self._say)
        if self._init is not None:
            self._init_record = start_from_blind(self.models, self._init, tc.init_from, tc.init_actor_from_blind)
            self.log_fn(
                f"[{self.stage}] started from the blind policy {tc.init_from}: {taken(self._init_record, self.models.lookahead)}"
            )
        # a copy of the run's own policy as the reference: the imitation term starts once it is taken
        actor = loss_policy(self.models) if self._student is not None else self.models.policy
        start = None if self._resume is not None else actor.state_dict()
        algo_now = self.imitation.build(self.model_cfg, actor, self.device, start, self._say)
        self._update = PPOUpdate.build(algo_now, actor, self.models.value, self.device, self.reference)

        self.frames = 0
        self.iteration = 0
        self.batch_envs = self.collection.batch_envs
        if self.algo.num_envs and self.batch_envs != int(self.algo.num_envs):
            warnings.warn(
                f"the env has {self.batch_envs} envs, algo preset {self.algo.num_envs}; hyperparameters assume the latter"
            )
        self.frames_per_batch = self.collection.frames_per_batch
        self.checkpoints: list[Path] = []
        self._earlier = run_export.earlier_checkpoints(self._resume, tc.resume)  # never pruned
        if self._resume is not None:
            self.load_state_dict(self._resume)
        self._rewards = RewardScheduler(parse_reward_schedule(tc.reward_schedule), self.collection, self._say)
        saved = dict(self._resume.get("scheduled_reward_scales") or {}) if self._resume else {}
        self._rewards.start(self.frames, saved, tc.env_module, tc.resume)
        self.tracker = EpisodeTracker()
        self.history: list[dict[str, Any]] = []
        """Per-iteration statistics of this process's iterations (what is logged)."""
        self.collection.start()
        if resume_line:
            self._say(resume_line)
        if self._env_resume is not None:  # after start(): building the collector resets the env
            self.collection.load_robots_state(self._env_resume)
            self.tracker.load_state_dict(self._env_resume["episodes"])
        self.collector = self.collection  # iterates batches, as a torchrl collector does
        self._curriculum = self.collection.curriculum_state()
        if self._resume is not None:
            # last, so that the first sampled action uses the checkpoint's RNG stream
            set_rng_state(self._resume["rng"])
        self._loggers = None
        self._overflow_warned = False

    # --- curriculum reporting (the env's own log lines stay inside worker processes) ----------
    def _curriculum_metrics(self) -> dict[str, float]:
        self._curriculum = self.collection.curriculum_state()  # also what a checkpoint keeps if a collector is lost
        return curriculum_metrics(self._curriculum)

    def _curriculum_summary(self, verbose: bool = False) -> str:
        m = self._curriculum_metrics()
        text = f"level {m.get('curriculum_level', float('nan')):.0f}"
        if "curriculum_mean_world_level" in m:
            text += f", mean world level {m['curriculum_mean_world_level']:.2f}"
        return text

    # --- log lines, the imitation reference, the update's parts ---------------------------------
    def _say(self, line: str) -> None:
        self.log_fn(f"[{self.stage}] {line}")

    @property
    def reference(self) -> torch.nn.Module | None:
        """The frozen policy of the imitation term (``None``: no term, or before the flat phase ends)."""
        return self.imitation.policy

    # the update owns the loss, the optimiser and the schedule; the trainer saves and steps them
    @property
    def loss(self) -> torch.nn.Module:
        return self._update.loss

    @property
    def optimizer(self) -> torch.optim.Optimizer:
        return self._update.optimizer

    @property
    def lr_schedule(self):
        return self._update.lr_schedule

    # --- state ---------------------------------------------------------------------------------
    def state_dict(self, curriculum: dict | None = None) -> dict[str, Any]:
        """Everything a checkpoint holds (readable with ``torch.load(weights_only=True)``); ``curriculum``:
        this state instead of the envs' own (which a lost collector can no longer give)."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "stage": self.stage,
            "model": self.model_cfg,
            "actuation": self.actuation,
            "commands": self.commands,
            "policy": self.models.policy.state_dict(),
            "value": self.models.value.state_dict(),
            "encoders": self.models.encoders_state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "lr_schedule": self.lr_schedule.state_dict(),
            "curriculum": to_container(self.collection.curriculum_state() if curriculum is None else curriculum),
            "frames": int(self.frames),
            "iteration": int(self.iteration),
            "rng": rng_state(),
            **self.imitation.state_dict(),
            **({"env_state": robots} if (robots := robots_state(self.collection, self.tracker)) is not None else {}),
            **({"init_from": self._init_record} if self._init_record is not None else {}),
            **(self._student.record() if self._student is not None else {}),
            **({"scheduled_reward_scales": dict(self._rewards.scheduled)} if self._rewards.scheduled else {}),
            # unknown (resumed from a checkpoint without it) stays unknown rather than restarting at 0
            **({"train_seconds": self.train_seconds()} if self.clock.prior is not None else {}),
            "run_checkpoints": [
                str(p) for p in run_export.run_candidates(self._earlier, self.checkpoints, self.train_cfg.keep_last)
            ],
        }

    def train_seconds(self, now: float | None = None) -> float | None:
        """Training time of the whole run until ``now`` (default: this moment) [s]: the earlier segments'
        plus this one's (``None``: resumed from a checkpoint that does not say)."""
        return self.clock.seconds(now)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore networks (with normaliser statistics), optimiser, LR schedule, curriculum and counters.
        (The RNG state is restored by the constructor once the collector exists.)"""
        try:
            self.models.policy.load_state_dict(state["policy"])
            self.models.value.load_state_dict(state["value"])
        except RuntimeError as err:
            raise CheckpointError(f"checkpoint networks do not match this model config: {err}") from err
        self.optimizer.load_state_dict(state["optimizer"])
        self.lr_schedule.load_state_dict(state["lr_schedule"])
        self.collection.load_curriculum_state(state["curriculum"])
        self.frames = int(state["frames"])
        self.iteration = int(state["iteration"])
        self.imitation.load_state_dict(state, self._update, self._say)

    def save(self, path: str | os.PathLike | None = None, curriculum: dict | None = None) -> Path:
        """Write a checkpoint (default ``<run_dir>/checkpoints/ckpt_<frames>.pt``) and prune old ones."""
        if path is None:
            path = self.run_dir / "checkpoints" / checkpoint_name(self.frames)
        path = save_checkpoint(path, self.state_dict(curriculum))
        if path not in self.checkpoints:
            self.checkpoints.append(path)
        self.checkpoints = prune(self.checkpoints, self.train_cfg.keep_last)
        return path

    # --- one PPO update --------------------------------------------------------------------------
    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """GAE + ``epochs x minibatches`` PPO steps on ``batch`` (``[*B, T]``), then the normaliser update
        (:class:`~torchloco.trainers.ppo_update.PPOUpdate`)."""
        return self._update(batch)

    # --- the loop -------------------------------------------------------------------------------
    def train(self) -> dict[str, Any]:
        """Run until a budget of ``train:`` is spent (:mod:`~torchloco.trainers.budget`); returns the summary dict."""
        tc = self.train_cfg
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._loggers = make_loggers(self.run_dir / "logs", self.train_cfg.loggers)
        self.clock.start()
        budget = Budget(tc, self.clock, self.frames)
        self.models.policy.train()
        self.models.value.train()
        stopped_by = "max_frames" if self.frames >= tc.max_frames else None
        if self.iteration < tc.critic_warmup_iterations:
            self._say(
                f"critic warm-up: iterations {self.iteration + 1}-{tc.critic_warmup_iterations} train the critic "
                "alone (the actor, its statistics and the learning rate stay as they are)"
            )
        last: dict[str, Any] = {}
        try:
            for batch in self.collector if stopped_by is None else ():
                interrupt.check()
                # collect
                self.frames += batch.numel()
                self.iteration += 1
                episodes, metrics = self.tracker.update(batch), batch_metrics(batch)
                collect_s = budget.lap()
                # update (only the critic while it warms up)
                warming = self.iteration <= tc.critic_warmup_iterations
                if self._update.freeze_actor and not warming:
                    self._say(f"critic warm-up over after {tc.critic_warmup_iterations} iterations: the actor learns")
                self._update.freeze_actor = warming
                stats = self.update(batch)
                self.collection.update_policy_weights()
                self.lr_schedule.step_iteration(self.frames / tc.max_frames)
                if self.imitation.due(self.frames):
                    self.imitation.anchor_policy(self.models.policy.state_dict(), self.frames, self._update, self._say)
                # curriculum (and the reward scales scheduled by frames)
                if self.collection.curriculum_update(self.frames):
                    self._say(f"curriculum: {self._curriculum_summary(verbose=True)}")
                self._rewards.advance(self.frames)
                metrics.update(self._curriculum_metrics())
                # log
                iteration_s, steps_per_s, eta = budget.end_iteration(self.frames, batch.numel())
                last = {
                    "frames": self.frames,
                    "iteration": self.iteration,
                    "steps_per_s": steps_per_s,
                    "collect_s": collect_s,
                    "update_s": iteration_s - collect_s,
                    "mean_return": episodes.mean_return(),
                    "episode_length": episodes.mean_length(),
                    "fall_rate": episodes.fall_rate(),
                    "episodes": episodes.count,
                    **metrics,
                    **stats,
                }
                self.history.append(last)
                if self.iteration % max(tc.log_every, 1) == 0:
                    self._overflow_warned = progress.note_physics_overflow(
                        self.collection, last, self._overflow_warned, self._say
                    )
                    recent = self.tracker.recent.stats()  # merged only when a line is printed
                    self.log_fn(
                        format_progress(self.stage, self.iteration, self.frames, steps_per_s, recent, metrics, eta)
                    )
                    log_scalars(self._loggers, last, self.frames)
                # checkpoint
                if tc.checkpoint_every and self.iteration % tc.checkpoint_every == 0:
                    self.save()
                # stop
                stopped_by = budget.spent(self.frames)
                if stopped_by is not None:
                    break
        except CollectorLost as err:
            raise self._stop_on_lost(err) from err
        return self._finish(stopped_by or "max_frames", last, budget)

    def _finish(self, stopped_by: str, last: dict[str, Any], budget: Budget) -> dict[str, Any]:
        """The final checkpoint and export, the end of the segment's clock, and the summary."""
        tc = self.train_cfg
        ckpt, recent = self.save(), self.tracker.recent.stats()
        export_path, averaged, selected = None, None, None
        if tc.export:
            candidates = run_export.run_candidates(self._earlier, self.checkpoints, self.train_cfg.keep_last)
            selected = run_export.select_for_export(
                self._select, candidates, stopped_by, self.cfg, self.device, self.run_dir, self._say
            )
            export_path, averaged = run_export.export_run(
                self.models.policy,
                self.run_dir,
                candidates,
                tc.export_average,
                self.actuation,
                self.commands,
                self._say,
                selected,
            )
        end = time.time()
        minutes = (end - budget.t0) / 60.0
        total_s = self.clock.stop(end)
        overflow = [h["physics_overflow"] for h in self.history if "physics_overflow" in h]
        return {
            "stage": self.stage,
            "stopped_by": stopped_by,
            "frames": self.frames,
            "iterations": self.iteration,
            "minutes": minutes,  # this segment's
            "total_minutes": total_s / 60.0 if total_s is not None else None,  # the run's, over its segments
            "first_iteration_s": budget.first_iteration_s,
            "device": str(self.device),
            "num_envs": self.batch_envs,
            "mean_return": recent.mean_return(),
            "episode_length": recent.mean_length(),
            "fall_rate": recent.fall_rate(),
            "steps_per_s": last.get("steps_per_s", math.nan),
            "vx": last.get("vx", math.nan),
            "vx_cmd": last.get("vx_cmd", math.nan),
            **({"physics_overflow": sum(overflow) / len(overflow)} if overflow else {}),
            **({"init_from": self._init_record} if self._init_record is not None else {}),
            **({"scheduled_reward_scales": dict(self._rewards.scheduled)} if self._rewards.scheduled else {}),
            "checkpoint": str(ckpt),
            "checkpoints": [str(p) for p in self.checkpoints],  # this run's kept ones, oldest first
            "export": str(export_path) if export_path else None,
            **({"export_averaged_from": [a["checkpoint"] for a in averaged["averaged_from"]]} if averaged else {}),
            **(
                {"export_selected": str(selected), "select_screen": str(self.run_dir / "select.json")}
                if selected
                else {}
            ),
            "run_dir": str(self.run_dir),
        }

    def _stop_on_lost(self, err: CollectorLost) -> CollectorLost:
        """A remote collector is gone: save the learner's state (with the curriculum as last gathered) and stop.
        Not continued on the rest: the batch size, the hyperparameters and each world's level assume all."""
        path = self.save(curriculum=self._curriculum)
        msg = (
            f"{err}. The run stopped; its state after iteration {self.iteration} ({self.frames:,} frames) is in "
            f"{path}: continue with train.resume={path}"
        )
        self._say(msg)
        return CollectorLost(msg, index=err.index)

    def close(self) -> None:
        """Shut the collector and the env down."""
        self.collection.close()


def run(cfg: Any, env_fns: EnvFns | None = None) -> dict[str, Any]:
    """Train the stage ``cfg.stage`` (``blind`` or ``lookahead``) and return the summary dict."""
    trainer = PPOTrainer(cfg, env_fns=env_fns)
    try:
        return trainer.train()
    finally:
        trainer.close()
