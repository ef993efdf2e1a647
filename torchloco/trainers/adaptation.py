"""The adaptation stage: train ``g_0`` on-policy with DAgger so that a privileged policy runs without privilege.

    python recipes/train.py +stage=adaptation train.init_from=pretrained:blind_stairs
    python recipes/train.py +experiment=adaptation_blind_stairs          # the published result

The teacher (a blind or lookahead checkpoint, or its export) is frozen. Each iteration, TorchRL's
``Collector`` rolls the frozen policy out with ``num_envs x steps_per_env`` steps: on each robot
the head acts either on the teacher's latents (``z = mu(e_t)``, ``gamma_t = delta(h_t)``) or on
``g_0``'s estimates from the proprio history, drawn per robot and iteration with the teacher's
share of :func:`teacher_share` (default: from 1 to 0 over the first 20% of ``train.max_frames``,
then the student alone). Labels are always the teacher's latents on the visited states;
``g_0`` is fitted to them with ``MSE(z) + MSE(gamma_t)`` (released: Adam 5e-3, StepLR(200, 0.1), one
epoch of four minibatches per iteration). The error on a batch's first minibatch, before any step on it, is the
on-policy error on states ``g_0`` has not been trained on; at the end a separate, held-out rollout (other
seeds) measures it with the student in control.

Writes, like the PPO stages: progress lines with ETA, CSV / TensorBoard logs, atomic checkpoints
(resume with ``train.resume``), and at the end the deployable policy ``export/policy.pt``: one
TorchScript file reading ``[proprio, proprio_history]`` (plus ``priv/h_ahead`` for a lookahead teacher,
whose ``gamma_{t+dt}`` comes from vision on a robot). With a ``select:`` node (``- /select: goal`` in a
preset's defaults) the run ends by screening its newest kept checkpoints (:mod:`torchloco.eval.select`, one
evaluation seed of its own) and exports the chosen one, as the PPO stages do: DAgger runs of one recipe end
tens of points apart on the stairs (docs/adaptation.md), and so do neighbouring checkpoints.
"""

from __future__ import annotations

import copy
import math
import time
from pathlib import Path
from typing import Any, Callable

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.collectors import Collector
from torchrl.envs.utils import ExplorationType

from torchloco import keys
from torchloco.configutil import cfg_get, resolve_device, resolve_workers, to_container
from torchloco.envs.config import canonical_actuation
from torchloco.modules import make_policy
from torchloco.modules.adaptation import (
    AdaptationNet,
    copy_proprio_stats,
    deployable_policy,
    make_adaptation_module,
)
from torchloco.checkpoint import (
    FORMAT,
    VERSION,
    CheckpointError,
    checkpoint_name,
    load_checkpoint,
    prune,
    rng_state,
    save_checkpoint,
    set_rng_state,
)
from torchloco.trainers import interrupt, run_export
from torchloco.trainers.adaptation_heldout import heldout_latent_errors
from torchloco.trainers.adaptation_update import DaggerUpdate
from torchloco.trainers.loggers import log_scalars, make_loggers
from torchloco.trainers.adaptation_start import STAGE, check_history, check_teacher_fits, g0_start, load_resume
from torchloco.trainers.adaptation_config import (  # the stage's settings, re-exported here
    TeacherStudentMix,
    adaptation_train_config,
    teacher_share,
)
from torchloco.trainers.ppo import EnvFns, seed_everything, train_config
from torchloco.trainers.teacher import Teacher, load_teacher, teacher_from_state, teacher_state


def _deployable(teacher: Teacher, g0: TensorDictModule, head: TensorDictModule):
    return deployable_policy(make_policy(head), g0, teacher.models.delta if teacher.lookahead else None)


def _student_head(teacher: Teacher, train: bool) -> TensorDictModule:
    """The head that acts: the teacher's, or with ``train`` a trainable copy of it (weights only: its
    observation statistics stay the teacher's)."""
    if not train:
        return teacher.models.head
    head = copy.deepcopy(teacher.models.head)
    for p in head.parameters():
        p.requires_grad_(True)
    return head


class AdaptationTrainer:
    """DAgger for ``g_0``; ``train()`` runs to the frame or time budget and returns the summary."""

    def __init__(self, cfg: Any, env_fns: EnvFns | None = None, log_fn: Callable[[str], None] = print) -> None:
        self.cfg, self.log_fn = cfg, log_fn
        stage = str(cfg_get(cfg, "stage", STAGE))
        if stage != STAGE:
            raise ValueError(f"AdaptationTrainer: stage {stage!r}; expected {STAGE!r}")
        self.train_cfg = tc = train_config(cfg_get(cfg, "train"))
        self.ac = adaptation_train_config(cfg_get(cfg, "adaptation"))
        self._select = run_export.export_selection(cfg_get(cfg, "select"), tc)
        self.device = resolve_device(cfg_get(cfg, "device", "auto"))
        # every file the config names is read before anything is built or written
        self._resume = load_resume(tc.resume, self.ac.model) if tc.resume else None
        if self._resume is not None:
            self.teacher = teacher_from_state(self._resume["teacher"], self.device)
        else:
            if not tc.init_from:
                raise ValueError(
                    "the adaptation stage needs a teacher: set train.init_from=PATH (a blind or lookahead "
                    "checkpoint or export) or pretrained:NAME (e.g. pretrained:blind_stairs)"
                )
            self.teacher = load_teacher(tc.init_from, self.device)
        t = self.teacher
        check_teacher_fits(self.ac.model, t)

        self.num_workers = resolve_workers(tc.num_workers, self.device, "train.num_workers")
        self.seed = int(cfg_get(cfg, "seed", 0) or 0)
        self.run_dir = Path(str(cfg_get(cfg, "run_dir", None) or f"runs/{STAGE}/{time.strftime('%Y-%m-%d_%H-%M-%S')}"))
        self.env_fns = env_fns or EnvFns.from_module(tc.env_module)
        self.env_node = self._env_node()
        start_iter = int(self._resume["iteration"]) if self._resume else 0
        seed_everything(self.seed + start_iter)
        self.env = self.env_fns.make_env(
            self.env_node, device=self.device, num_workers=self.num_workers, seed=self.seed + start_iter
        )
        check_history(self.env.observation_spec, self.ac.model)

        self.g0 = make_adaptation_module(self.ac.model).to(self.device)
        copy_proprio_stats(self.g0, t.models.head)
        self.net: AdaptationNet = self.g0.module
        self.mix = TeacherStudentMix(self.g0)
        self.head = _student_head(t, self.ac.train_head)
        self.acting = make_policy(self.head, TensorDictSequential(t.models.encoder, self.mix))
        self.labels = t.models.encoder
        groups = [{"params": [p for p in self.net.parameters() if p.requires_grad], "lr": self.ac.lr}]
        if self.ac.train_head:
            groups.append({"params": [p for p in self.head.parameters() if p.requires_grad], "lr": self.ac.head_lr})
        self.optimizer = torch.optim.Adam(groups)
        self.lr_schedule = torch.optim.lr_scheduler.StepLR(
            self.optimizer, step_size=self.ac.lr_step, gamma=self.ac.lr_gamma
        )
        self.dagger = DaggerUpdate(
            self.net, self.head, t.models.head, self.labels, self.optimizer, self.lr_schedule, self.ac
        )
        self.frames = self.iteration = 0
        self.checkpoints: list[Path] = []
        self.batch_envs = int(self.env.batch_size.numel())
        self.frames_per_batch = self.batch_envs * self.ac.steps_per_env
        if self._resume is not None:
            self._load(self._resume)
        elif self.ac.init_g0_from:
            self.g0.load_state_dict(g0_start(self.ac.init_g0_from, t, self.ac.model))
            self.net.norm.frozen = True
            log_fn(f"[{STAGE}] g_0 starts from the g_0 of {self.ac.init_g0_from}")
        self.collector = Collector(
            self.env,
            self.acting,
            frames_per_batch=self.frames_per_batch,
            total_frames=-1,
            device=self.device,
            storing_device=self.device,
            exploration_type=ExplorationType.DETERMINISTIC,
            auto_register_policy_transforms=False,
        )
        if self._resume is not None:
            set_rng_state(self._resume["rng"])
        self.history: list[dict[str, Any]] = []
        self._set_share()

    # --- set-up ---------------------------------------------------------------------------------
    def _env_node(self) -> dict:
        """``cfg.env`` with the history ``g_0`` reads and the teacher's action settings."""
        node = dict(to_container(cfg_get(self.cfg, "env")) or {})
        node["proprio_history"] = self.ac.model.history
        if self.teacher.actuation is not None:
            actuation = canonical_actuation(self.teacher.actuation)
            changed = {k: v for k, v in actuation.items() if canonical_actuation({k: node.get(k, v)})[k] != v}
            if changed:
                self.log_fn(f"[{STAGE}] using the teacher's " + ", ".join(f"env.{k}={v}" for k, v in changed.items()))
            node.update(actuation)
        return node

    def _set_share(self) -> float:
        share = teacher_share(self.ac, self.frames, self.train_cfg.max_frames)
        gen = torch.Generator().manual_seed(self.seed * 1_000_003 + self.iteration)
        self.mix.use_teacher = (torch.rand(tuple(self.env.batch_size), generator=gen) < share).to(self.device)
        self.share = share
        return share

    # --- state ------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        t = self.teacher
        return {
            "format": FORMAT,
            "version": VERSION,
            "stage": STAGE,
            "model": t.model_cfg,
            "actuation": t.actuation,
            "commands": t.commands,
            "policy": _deployable(t, self.g0, self.head).state_dict(),
            **({"head": self.head.state_dict()} if self.ac.train_head else {}),
            "value": t.models.value.state_dict(),
            "adaptation": self.ac.model.to_dict(),
            "g0": self.g0.state_dict(),
            "teacher": teacher_state(t),
            "optimizer": self.optimizer.state_dict(),
            "lr_schedule": self.lr_schedule.state_dict(),
            "curriculum": {},
            "frames": int(self.frames),
            "iteration": int(self.iteration),
            "rng": rng_state(),
        }

    def _load_networks(self, state: dict[str, Any]) -> None:
        """``g_0`` (and the trained head) of an adaptation checkpoint of this run's settings."""
        self.g0.load_state_dict(state["g0"])
        self.net.norm.frozen = True
        if self.ac.train_head != ("head" in state):
            raise CheckpointError(
                f"adaptation.train_head = {self.ac.train_head} but the checkpoint was "
                f"{'' if 'head' in state else 'not '}trained with it: resume with the setting it was trained with"
            )
        if self.ac.train_head:
            self.head.load_state_dict(state["head"])

    def _load(self, state: dict[str, Any]) -> None:
        self._load_networks(state)
        self.optimizer.load_state_dict(state["optimizer"])
        self.lr_schedule.load_state_dict(state["lr_schedule"])
        self.frames, self.iteration = int(state["frames"]), int(state["iteration"])

    def save(self) -> Path:
        path = save_checkpoint(self.run_dir / "checkpoints" / checkpoint_name(self.frames), self.state_dict())
        if path not in self.checkpoints:
            self.checkpoints.append(path)
        self.checkpoints = prune(self.checkpoints, self.train_cfg.keep_last)
        return path

    # --- one iteration ------------------------------------------------------------------------------
    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """Fit ``g_0`` to the teacher's latents on ``batch`` (:class:`~torchloco.trainers.adaptation_update.DaggerUpdate`)."""
        return self.dagger(batch)

    def _student_episodes(self, batch: TensorDictBase) -> dict[str, float]:
        """Episodes that ended in ``batch``, on the robots the student drove and on the teacher's: counts and
        the share that fell (the teacher's is the baseline of the same terrain)."""
        student = ~self.mix.use_teacher.reshape(*batch.shape[:-1], 1).expand(*batch.shape).to(batch.device)
        done = batch.get((keys.NEXT, keys.DONE)).reshape(batch.shape)
        fell = batch.get((keys.NEXT, keys.TERMINATED)).reshape(batch.shape) & done
        out = {}
        for who, mask in (("student", student), ("teacher", ~student)):
            ended = int((done & mask).sum())
            out[f"{who}_episodes"] = ended
            out[f"{who}_fall_rate"] = float((fell & mask).sum()) / ended if ended else math.nan
        return out

    # --- the loop -----------------------------------------------------------------------------------
    def train(self) -> dict[str, Any]:
        tc = self.train_cfg
        self.run_dir.mkdir(parents=True, exist_ok=True)
        loggers = make_loggers(self.run_dir / "logs", tc.loggers)
        t0 = time.time()
        t_train = None
        budget_s = float(tc.max_minutes) * 60.0 if tc.max_minutes else math.inf
        stopped_by = "max_frames"
        last: dict[str, Any] = {}
        frames0 = self.frames
        if self.frames < tc.max_frames:
            t_iter = time.time()
            for batch in self.collector:
                interrupt.check()
                self.frames += batch.numel()
                self.iteration += 1
                students = self._student_episodes(batch)
                t_collect = time.time() - t_iter
                stats = self.update(batch)
                self.collector.update_policy_weights_()
                now = time.time()
                if t_train is None:
                    t_train, frames0 = now, self.frames
                elapsed = now - t_train
                rate = (self.frames - frames0) / elapsed if elapsed > 0 else batch.numel() / max(now - t_iter, 1e-9)
                eta = max(0.0, min((tc.max_frames - self.frames) / max(rate, 1e-9), budget_s - elapsed))
                last = {
                    "frames": self.frames,
                    "iteration": self.iteration,
                    "teacher_share": self.share,
                    "steps_per_s": batch.numel() / max(now - t_iter, 1e-9),
                    "collect_s": t_collect,
                    "update_s": now - t_iter - t_collect,
                    **students,
                    **stats,
                }
                self.history.append(last)
                t_iter = now
                if self.iteration % max(tc.log_every, 1) == 0:
                    self.log_fn(self._progress(last, eta))
                    log_scalars(loggers, last, self.frames)
                if tc.checkpoint_every and self.iteration % tc.checkpoint_every == 0:
                    self.save()
                if self.frames >= tc.max_frames:
                    break
                if elapsed >= budget_s:
                    stopped_by = "max_minutes"
                    break
                self._set_share()
        ckpt = self.save()
        selected = None
        if tc.export:
            candidates = run_export.run_candidates([], self.checkpoints, tc.keep_last)
            selected = run_export.select_for_export(
                self._select, candidates, stopped_by, self.cfg, self.device, self.run_dir, self.log_fn
            )
        frames = self.frames
        if selected is not None:  # training is over: the chosen g_0 is the one exported and measured
            state = load_checkpoint(selected)
            self._load_networks(state)
            frames = int(state["frames"])
        export_path = self._export(frames) if tc.export else None
        heldout = self.heldout_errors() if self.ac.heldout_steps else {}
        return {
            "stage": STAGE,
            "stopped_by": stopped_by,
            "frames": self.frames,
            "iterations": self.iteration,
            "minutes": (time.time() - t0) / 60.0,
            "device": str(self.device),
            "num_envs": self.batch_envs,
            "teacher": self.teacher.source,
            "mse_z": last.get("mse_z", math.nan),
            "mse_gamma": last.get("mse_gamma", math.nan),
            "student_fall_rate": last.get("student_fall_rate", math.nan),
            **heldout,
            "checkpoint": str(ckpt),
            "export": str(export_path) if export_path else None,
            **(
                {"export_selected": str(selected), "select_screen": str(self.run_dir / "select.json")}
                if selected
                else {}
            ),
            "run_dir": str(self.run_dir),
        }

    def _progress(self, s: dict[str, Any], eta: float) -> str:
        eta_txt = (
            "--"
            if not math.isfinite(eta)
            else f"{int(eta // 3600)}h{int(eta % 3600 // 60):02d}m"
            if eta >= 3600
            else f"{int(eta // 60)}m{int(eta % 60):02d}s"
        )

        def falls(who: str) -> str:
            rate = s[f"{who}_fall_rate"]
            return f"{'--' if not math.isfinite(rate) else f'{100 * rate:.0f}%'} of {s[f'{who}_episodes']}"

        return (
            f"[{STAGE}] it {s['iteration']:5d}  frames {s['frames']:>12,}  {s['steps_per_s']:>9,.0f} steps/s  "
            f"mse z {s['mse_z']:.4f} gamma {s['mse_gamma']:.4f}  "
            + (f"readout {s['train_mse_readout']:.3f} (R^2 {s['readout_r2']:.2f})  " if "readout_r2" in s else "")
            + f"teacher share {s['teacher_share']:.2f}  "
            f"episodes that fell: student {falls('student')}, teacher {falls('teacher')}  lr {s['lr']:.1e}  "
            f"ETA {eta_txt}"
        )

    def _export(self, frames: int) -> Path:
        """``export/policy.pt``: the deployable policy as it stands, trained for ``frames``."""
        from torchloco.deploy.export import export_policy

        path = self.run_dir / "export" / "policy.pt"
        source = {"stage": STAGE, "teacher": self.teacher.source, "frames": int(frames)}
        export_policy(
            _deployable(self.teacher, self.g0, self.head),
            path,
            actuation=self.teacher.actuation,
            commands=self.teacher.commands,
            source=source,
        )
        return path

    def heldout_errors(self) -> dict[str, float]:
        """Latent errors of ``g_0`` with the student in control, ``heldout_steps`` control steps of every robot
        on an env of other seeds than training's (:func:`~torchloco.trainers.adaptation_heldout.heldout_latent_errors`)."""
        env = self.env_fns.make_env(
            self.env_node, device=self.device, num_workers=self.num_workers, seed=self.seed + 1_000_000
        )
        try:
            return heldout_latent_errors(env, self.acting, self.mix, self.dagger, self.ac.heldout_steps, self.device)
        finally:
            env.close()
            self._set_share()

    def close(self) -> None:
        try:
            self.collector.shutdown()
        finally:
            if not self.env.is_closed:
                self.env.close()


def run(cfg: Any, env_fns: EnvFns | None = None) -> dict[str, Any]:
    """Train ``g_0`` for ``cfg.train.init_from`` (or resume ``cfg.train.resume``) and return the summary."""
    trainer = AdaptationTrainer(cfg, env_fns=env_fns)
    try:
        return trainer.train()
    finally:
        trainer.close()
