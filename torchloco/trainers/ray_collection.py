"""K remote collectors on a Ray cluster, behind ``torchrl.collectors.distributed.RayCollector``.

Each collector is a Ray actor holding one ``Collector`` over a batched env of ``num_envs / K``
robots (built by ``train.env_module`` in that process, on its own core or GPU) and a copy of the
policy. One iteration: every collector rolls ``steps_per_env`` steps with the weights it was last
sent (sync mode: the batch is the stack of all K rollouts, ``[K, num_envs / K, T]``), the learner
updates on the driver, then pushes the new weights (normaliser statistics included) to all K.

The curriculum is one across collectors, as it is across ``ParallelEnv`` workers: every collector is
told the same global frame count; per-world state (levels, kinds) is concatenated in collector
order when gathered and sliced back per collector when restored.

A collector that dies (its process or node is gone) is not replaced: the batch size, the
hyperparameters and each world's curriculum level assume all K. The next call that reaches it
raises :class:`CollectorLost`, naming it; the trainer then stops (see ``PPOTrainer.train``).
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass
from typing import Any, Callable, Iterator

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.collectors import Collector

from torchloco.configutil import dataclass_from, to_container
from torchloco.trainers.env_contract import EnvFns, merge_curriculum_states, split_curriculum_state

FRAMES_LIMIT = 2**62
"""RayCollector's ``total_frames``: the trainer, not the collector, decides when to stop."""


@dataclass
class RayConfig:
    """``train.ray``: where the collectors run and what each one holds."""

    address: str = "local"
    """``local``: start a Ray instance sized to this machine; else a cluster to join (``auto``: the one
    ``ray start`` runs on this node; ``HOST:6379``; ``ray://HOST:10001`` for Ray Client)."""
    num_collectors: int | str = "auto"
    """Remote collectors; ``auto``: as many as the cluster's CPUs (GPUs, with ``gpus_per_collector``) allow."""
    cpus_per_collector: float = 1.0
    """CPUs Ray reserves per collector (Warp's CPU kernels use one thread: 1 per env process)."""
    gpus_per_collector: float = 0.0
    """GPUs per collector; 1: each collector simulates its robots on a GPU of its own."""
    workers_per_collector: int = 1
    """Env processes inside each collector (``ParallelEnv``); reserve as many CPUs with ``cpus_per_collector``."""
    collector_device: str = "auto"
    """Device of each collector's env and policy copy; ``auto``: ``cuda:0`` (its own GPU) with GPUs, else ``cpu``."""

    def __post_init__(self) -> None:
        if not isinstance(self.address, str) or not self.address:
            raise ValueError(f"train.ray.address = {self.address!r}; expected 'local', 'auto' or a cluster address")
        if str(self.num_collectors) != "auto" and (
            not str(self.num_collectors).isdigit() or int(self.num_collectors) < 1
        ):
            raise ValueError(f"train.ray.num_collectors = {self.num_collectors!r}; expected an integer >= 1 or 'auto'")
        if float(self.cpus_per_collector) < 0 or float(self.gpus_per_collector) < 0:
            raise ValueError(
                f"train.ray.cpus_per_collector = {self.cpus_per_collector}, gpus_per_collector = "
                f"{self.gpus_per_collector}; expected numbers >= 0"
            )
        if int(self.workers_per_collector) < 1:
            raise ValueError(f"train.ray.workers_per_collector = {self.workers_per_collector}; expected >= 1")


def ray_config(node: Any) -> RayConfig:
    """A :class:`RayConfig` from a mapping / OmegaConf node (``None``: defaults; unknown keys raise)."""
    return dataclass_from(RayConfig, node, "train.ray")


class CollectorLost(RuntimeError):
    """A remote collector died: its process was killed or crashed, or its node left the cluster."""

    def __init__(self, message: str, index: int | None = None) -> None:
        super().__init__(message)
        self.index = index
        """Which collector (``None``: not known)."""


class RemoteEnv:
    """Picklable env constructor, run in a collector's process."""

    def __init__(self, env_module: str, env_cfg: dict, device: str, num_workers: int, seed: int) -> None:
        self.env_module, self.env_cfg, self.device = env_module, env_cfg, device
        self.num_workers, self.seed = num_workers, seed

    def __call__(self):
        torch.set_num_threads(1)  # the core is the env's; the policy copy is a few small matrices
        torch.manual_seed(self.seed)  # the collector's action noise
        fns = EnvFns.from_module(self.env_module)
        return fns.make_env(self.env_cfg, device=self.device, num_workers=self.num_workers, seed=self.seed)


class EnvCollector(Collector):
    """A ``Collector`` that also answers the env contract for its own env (one per Ray actor)."""

    def __init__(self, *args, env_module: str, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._env_fns = EnvFns.from_module(env_module)

    def __repr__(self) -> str:  # Ray prefixes an actor's log lines with it
        return f"collector {getattr(self, 'worker_idx', '?')}"

    def __bool__(self) -> bool:
        # Ray tests the actor's truth when an error in __init__ is stored; BaseCollector.__len__ would read
        # attributes not yet set and kill the process, hiding the error
        return True

    def where(self) -> dict:
        import socket

        import ray

        return {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "ip": ray.util.get_node_ip_address(),
            "gpus": [str(g) for g in ray.get_gpu_ids()],
            "batch": list(self.env.batch_size),
        }

    def specs(self) -> tuple:
        return self.env.observation_spec, self.env.action_spec

    def env_call(self, name: str, *args):
        return getattr(self._env_fns, name)(self.env, *args)

    def load_curriculum(self, state: dict) -> None:
        self._env_fns.load_curriculum_state(self.env, state)
        self.reset()  # the first rollout starts on the restored terrain, as a local resume does


def connect(cfg: RayConfig) -> bool:
    """Join (or start) Ray; True when this call started it, so that closing should stop it."""
    try:
        import ray
    except ImportError as err:
        raise RuntimeError("train.collector=ray needs Ray: pip install 'torchloco[ray]'") from err
    if ray.is_initialized():
        return False
    if cfg.address == "local":
        ray.init(num_cpus=os.cpu_count() or 1, include_dashboard=False)
    else:
        ray.init(address=cfg.address)
    return True


def resolve_num_collectors(cfg: RayConfig) -> int:
    """``train.ray.num_collectors`` against the cluster's resources (Ray would wait forever for too few)."""
    import ray

    res = ray.cluster_resources()
    cpus, gpus = float(res.get("CPU", 0)), float(res.get("GPU", 0))
    per_cpu, per_gpu = float(cfg.cpus_per_collector), float(cfg.gpus_per_collector)
    fits = min(int(cpus // per_cpu) if per_cpu else 1 << 30, int(gpus // per_gpu) if per_gpu else 1 << 30)
    n = fits if str(cfg.num_collectors) == "auto" else int(cfg.num_collectors)
    if n < 1 or n > fits:
        raise ValueError(
            f"train.ray.num_collectors = {cfg.num_collectors}: the Ray cluster ({cfg.address}) has {cpus:g} CPUs "
            f"and {gpus:g} GPUs, room for {fits} collectors of {per_cpu:g} CPUs and {per_gpu:g} GPUs; "
            "expected at least 1 and at most that many"
        )
    return n


def traffic_per_iteration(policy: torch.nn.Module, batch: TensorDictBase, num_collectors: int) -> dict[str, int]:
    """Bytes over the network per iteration: the weights to each collector and the batch back."""
    weights = int(TensorDict.from_module(policy).bytes())
    return {
        "weights_per_collector": weights,
        "weights": weights * num_collectors,
        "batch": int(batch.bytes()),
        "batch_per_frame": int(batch.bytes()) // max(batch.numel(), 1),
    }


class RayCollection:
    """The trainer's collection on Ray (``train.collector=ray``); see the module docstring."""

    kind = "ray"

    def __init__(
        self,
        env_module: str,
        env_cfg: Any,
        cfg: RayConfig,
        *,
        seed: int,
        learner_device: torch.device,
        log_fn: Callable[[str], None] = print,
    ) -> None:
        self.cfg, self.env_module, self.learner_device, self.log_fn = cfg, env_module, learner_device, log_fn
        self.env = None  # the envs live in the collector processes
        self.env_fns = EnvFns.from_module(env_module)  # here only to know which optional parts it has
        env = dict(to_container(env_cfg) or {})
        if "num_envs" not in env:
            raise ValueError(
                "train.collector=ray splits env.num_envs over the collectors; the env config has no num_envs"
            )
        self._owns_ray = connect(cfg)
        try:
            self.num_collectors = k = resolve_num_collectors(cfg)
            total, workers = int(env["num_envs"]), int(cfg.workers_per_collector)
            if total % (k * workers):
                raise ValueError(
                    f"env.num_envs = {total} does not split over {k} Ray collectors x {workers} workers "
                    f"(train.ray.num_collectors, workers_per_collector); expected a multiple of {k * workers}"
                )
        except Exception:
            self._stop_ray()
            raise
        self.per_collector = total // k
        dev = cfg.collector_device
        self.collector_device = (
            ("cuda:0" if float(cfg.gpus_per_collector) > 0 else "cpu") if dev == "auto" else str(dev)
        )
        # seeds as a ParallelEnv of k x workers processes would give them
        self._factories = [
            RemoteEnv(
                env_module, {**env, "num_envs": self.per_collector}, self.collector_device, workers, seed + c * workers
            )
            for c in range(k)
        ]
        self._rc = None
        self._actors: list = []
        self._where: list[dict] = []

    # --- building -------------------------------------------------------------------------------
    def open(self, policy: torch.nn.Module, steps_per_env: int) -> None:
        """Start the K collectors (each builds its env) with a copy of ``policy``."""
        from torchrl.collectors.distributed import RayCollector

        self._policy, self._steps = policy, int(steps_per_env)
        remote = {"num_cpus": float(self.cfg.cpus_per_collector)}
        if float(self.cfg.gpus_per_collector) > 0:
            remote["num_gpus"] = float(self.cfg.gpus_per_collector)
        try:
            self._rc = RayCollector(
                self._factories,
                copy.deepcopy(policy).to("cpu"),  # pickled to every collector: not the learner's CUDA tensors
                frames_per_batch=self.frames_per_batch,
                total_frames=FRAMES_LIMIT,
                collector_class=EnvCollector,
                collector_kwargs={"env_module": self.env_module, "auto_register_policy_transforms": False},
                device=self.collector_device,
                storing_device="cpu",
                sync=True,
                remote_configs=remote,
            )
            # our own list: the RayCollector empties its own when an error leaves its iterator
            self._actors = list(self._rc.remote_collectors)
            self._where = self._gather([c.where.remote() for c in self._actors], "starting")
        except Exception as err:
            self.close()
            if _is_actor_error(err):
                raise CollectorLost(f"a Ray collector failed to start: {_cause(err)}") from err
            raise
        self.log_fn(f"[ray] {self.describe()}")

    def start(self) -> None:
        self.update_policy_weights()  # the learner's weights (a resumed checkpoint's) before the first batch

    @property
    def observation_spec(self):
        return self._specs()[0]

    @property
    def action_spec(self):
        return self._specs()[1]

    def _specs(self) -> tuple:
        if not hasattr(self, "_spec_cache"):
            self._spec_cache = self._gather(self._actors[0].specs.remote(), "reading specs")
        return self._spec_cache

    @property
    def batch_envs(self) -> int:
        return self.per_collector * self.num_collectors

    @property
    def frames_per_batch(self) -> int:
        return self.batch_envs * self._steps

    def describe(self) -> str:
        nodes = sorted({w["ip"] for w in self._where})
        res = f"{float(self.cfg.cpus_per_collector):g} CPU" + (
            f", {float(self.cfg.gpus_per_collector):g} GPU" if float(self.cfg.gpus_per_collector) else ""
        )
        return (
            f"{self.num_collectors} Ray collectors x {self.per_collector} envs ({res} each, env on "
            f"{self.collector_device}) on {len(nodes)} node(s) {nodes}; Ray at {self.cfg.address}"
        )

    # --- the loop -------------------------------------------------------------------------------
    def __iter__(self) -> Iterator[TensorDictBase]:
        it = iter(self._rc)
        while True:
            try:
                batch = next(it)
            except StopIteration:
                return
            except Exception as err:
                if _is_actor_error(err):
                    raise self._lost(err, "collecting a batch") from err
                raise
            yield batch if batch.device == self.learner_device else batch.to(self.learner_device)

    def update_policy_weights(self) -> None:
        weights = TensorDict.from_module(self._policy).data.to("cpu")
        try:
            self._rc.update_policy_weights_(weights)
        except Exception as err:
            if _is_actor_error(err):
                raise self._lost(err, "receiving the policy's weights") from err
            raise

    # --- the env contract, on every collector's env -----------------------------------------------
    def _call_all(self, name: str, *args) -> list:
        return self._gather([c.env_call.remote(name, *args) for c in self._actors], f"running {name}")

    def _gather(self, refs, what: str):
        import ray

        try:
            return ray.get(refs)
        except Exception as err:
            if _is_actor_error(err):
                raise self._lost(err, what) from err
            raise

    def _lost(self, err: Exception, what: str) -> CollectorLost:
        dead = getattr(err, "actor_id", None)
        index = next((i for i, a in enumerate(self._actors) if dead and a._ray_actor_id.hex() == dead), None)
        if index is None:
            index = self._first_dead()
        who = (
            f"collector {index} of {self.num_collectors}"
            if index is not None
            else f"a collector of {self.num_collectors}"
        )
        if index is not None and index < len(self._where):
            w = self._where[index]
            who += f" (pid {w['pid']} on {w['host']} {w['ip']})"
        return CollectorLost(f"Ray {who} died while {what}: {_cause(err)}", index=index)

    def _first_dead(self, timeout_s: float = 10.0) -> int | None:
        """The first collector that does not answer (``None``: all do, or none could be asked)."""
        import ray

        for i, actor in enumerate(self._actors):
            try:
                ray.get(actor.__ray_ready__.remote(), timeout=timeout_s)
            except Exception:
                return i
        return None

    def curriculum_update(self, frames: int) -> bool:
        return any(self._call_all("curriculum_update", int(frames)))

    def curriculum_state(self) -> dict:
        return merge_curriculum_states(self._call_all("curriculum_state"))

    def load_curriculum_state(self, state: dict) -> None:
        parts = split_curriculum_state(dict(state), self.per_collector, self.num_collectors)
        self._gather([c.load_curriculum.remote(p) for c, p in zip(self._actors, parts)], "restoring the curriculum")

    @property
    def has_physics_overflow(self) -> bool:
        return self.env_fns.physics_overflow is not None

    def physics_overflow(self) -> float:
        shares = self._call_all("physics_overflow")
        return float(sum(shares) / len(shares))

    @property
    def has_reward_scales(self) -> bool:
        return self.env_fns.set_reward_scales is not None

    def set_reward_scales(self, scales: dict[str, float]) -> dict[str, float]:
        in_force = self._call_all("set_reward_scales", dict(scales))
        if any(s != in_force[0] for s in in_force[1:]):
            raise RuntimeError(f"Ray collectors hold different reward scales after set_reward_scales: {in_force}")
        return in_force[0]

    def close(self) -> None:
        import ray

        try:
            if self._rc is not None:
                self._rc.shutdown()
            for actor in self._actors:  # those the RayCollector no longer lists
                ray.kill(actor, no_restart=True)
        finally:
            self._stop_ray()

    def _stop_ray(self) -> None:
        import ray

        if self._owns_ray and ray.is_initialized():
            ray.shutdown()
        self._owns_ray = False


def _is_actor_error(err: Exception) -> bool:
    from ray.exceptions import RayActorError

    return isinstance(err, RayActorError)


def _cause(err: Exception) -> str:
    """The first line of a Ray error and the line that says why the actor is dead, if any; for an error
    raised while a collector was built, its last line (the exception itself, after the traceback)."""
    lines = [ln.strip() for ln in str(err).splitlines() if ln.strip()]
    if getattr(err, "actor_init_failed", False) and lines:
        return lines[-1]
    why = next(
        (ln.split(". ")[0].rstrip(".") + "." for ln in lines if ln.startswith("The actor is dead because")), None
    )
    return " ".join(dict.fromkeys([lines[0] if lines else type(err).__name__, *([why] if why else [])]))
