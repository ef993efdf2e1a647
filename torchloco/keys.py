"""Every TensorDict key torchloco reads or writes, in one place.

Keys are grouped the way the method groups its signals:

* top level: what a deployed robot has (``proprio``, ``command``, ``action``);
* ``priv``: privileged simulator quantities, only available in simulation (``e_t``, ``h_t``, ``h_{t+dt}``);
* ``latent``: the 10-dim latent ``[z (8), gamma_t (1), gamma_{t+dt} (1)]`` produced by ``mu``/``delta``,
  by the adaptation module ``g_0`` or by the vision module ``g_i``;
* ``sensors``: measurements kept for metrics, logs and the CMS buffer;
* ``camera``: egocentric frames;
* ``log``: per-step diagnostics (reward terms) that no module consumes.

Modules only meet the environment through these names: swap the producer of ``LATENT_Z`` (``mu`` in
simulation, ``g_0`` on the robot) and the consumer (the policy) does not change.
"""

from __future__ import annotations

# --- what a real robot has -------------------------------------------------------------------
PROPRIO = "proprio"
"""Base observation, 42 values: ``[roll, pitch (2), q - q_default (12), qd (12), a_{t-1} (12), command (4)]``."""
COMMAND = "command"
"""Velocity command, 4 values: ``[vx [m/s], vy [m/s], wz [rad/s], heading slot (unused, 0)]``."""
ACTION = "action"
"""12 joint-position offsets from the default pose (before scaling), in the robot's joint order."""
PROPRIO_HISTORY = "proprio_history"
"""Last 50 base observations, ``[50, 42]``, oldest first: input of the adaptation module ``g_0``."""

# --- privileged simulator quantities ---------------------------------------------------------
PRIV = "priv"
EXTRINSICS = (PRIV, "extrinsics")
"""``e_t``, 23 values: foot contacts (4), trunk mass offset and COM x/y (3), motor strength (12),
friction (1), filtered base vx, vy, wz (3)."""
EXTRINSICS_PARTS = {
    "contacts": (0, 4),
    "payload_com": (4, 7),
    "motor_strength": (7, 19),
    "friction": (19, 20),
    "base_velocity": (20, 23),
}
"""Where each part of ``e_t`` lies, ``name: (start, end)``: the names ``model.mu_ignores`` takes."""
BASE_VELOCITY_VALUES = {"vx": (20, 21), "vy": (21, 22), "yaw_rate": (22, 23)}
"""The three values of ``e_t``'s ``base_velocity`` one by one, ``name: (start, end)``."""
TERRAIN_NOW = (PRIV, "h_t")
"""``h_t``, 2 values: rear-foot minus front-foot terrain height on the right and left side [m]."""
TERRAIN_AHEAD = (PRIV, "h_ahead")
"""``h_{t+dt}``, 2 values: for each front foot, terrain height at d ahead minus 5 cm behind that point [m]."""
TERRAIN_AHEAD_SWEEP = (PRIV, "h_ahead_sweep")
"""``[len(distances), 2]``: ``h_{t+dt}`` at every configured lookahead distance (for the lookahead sweep)."""

# --- latents ---------------------------------------------------------------------------------
LATENT = "latent"
LATENT_Z = (LATENT, "z")
"""``z_t = mu(e_t)``, 8 values."""
LATENT_GAMMA_NOW = (LATENT, "gamma_t")
"""``gamma_t = delta(h_t)``, 1 value."""
LATENT_GAMMA_AHEAD = (LATENT, "gamma_ahead")
"""``gamma_{t+dt} = delta(h_{t+dt})``, 1 value."""
LATENT_ALL = (LATENT, "all")
"""``[z, gamma_t, gamma_{t+dt}]``, 10 values: what ``g_0`` and ``g_i`` predict."""

# --- sensors kept for metrics and logs -------------------------------------------------------
SENSORS = "sensors"
ROLL_PITCH = (SENSORS, "roll_pitch")
"""IMU roll and pitch [rad]."""
BASE_LIN_VEL = (SENSORS, "base_lin_vel")
"""Trunk linear velocity in the trunk (body) frame [m/s]."""
BASE_ANG_VEL = (SENSORS, "base_ang_vel")
"""Trunk angular velocity in the body frame [rad/s]."""
BASE_POS = (SENSORS, "base_pos")
"""Trunk position in its world's frame [m]."""
ODOMETRY = (SENSORS, "odometry")
"""Distance travelled along the heading since the episode began [m], 1 value."""
JOINT_TORQUE = (SENSORS, "joint_torque")
"""Applied joint torques after limits [N m], 12 values."""
FOOT_CONTACT = (SENSORS, "foot_contact")
"""Binary foot contacts, 4 values (FR, FL, RR, RL)."""
TIME = (SENSORS, "time")
"""Seconds since the episode began."""
EPISODE_ID = (SENSORS, "episode_id")
"""A number unique to each episode of a run (int64)."""
TERRAIN_HEIGHT = (SENSORS, "terrain_height")
"""Terrain height under the trunk [m]."""

# --- camera ----------------------------------------------------------------------------------
CAMERA = "camera"
CAMERA_GRAY = (CAMERA, "gray")
"""Grayscale frame, uint8 ``[H, W]``."""
CAMERA_DEPTH = (CAMERA, "depth")
"""Depth frame [m], float32 ``[H, W]``."""
CAMERA_IS_NEW = (CAMERA, "is_new")
"""True on the control step at which the camera produced a new frame (camera rate < control rate)."""
FRAMES = "frames"
"""Stacked frames for the vision module, ``[3, H, W]`` (current, -k, -2k)."""
IMU_HISTORY = "imu_history"
"""Last 50 ``[roll, pitch]`` + command readings for the vision module, ``[50, 6]``."""
CMS_LABEL = "cms_label"
"""Time-shifted proprioceptive estimate used as the CMS target."""

# --- diagnostics -----------------------------------------------------------------------------
LOG = "log"
REWARD_TERMS = (LOG, "reward_terms")
"""One entry per registered reward term, already scaled."""
EXPLODED = (LOG, "exploded")
"""True where a world's state went non-finite or beyond physical bounds this step."""
TERMINATION_CAUSE = (LOG, "termination_cause")
"""Why a world terminated this step: a bit per rule of ``TERMINATION_CAUSES`` (0 when it did not), int64."""
TERMINATION_CAUSES = ("roll", "pitch", "height", "yaw", "body_contact", "exploded")
"""The termination rules in bit order: cause ``c`` is set when ``value & (1 << c)``."""

# --- TorchRL's own names (re-exported so code never spells them) -----------------------------
REWARD = "reward"
DONE = "done"
TERMINATED = "terminated"
TRUNCATED = "truncated"
NEXT = "next"
RESET = "_reset"
LOC = "loc"
SCALE = "scale"
SAMPLE_LOG_PROB = "action_log_prob"
STATE_VALUE = "state_value"
ADVANTAGE = "advantage"
VALUE_TARGET = "value_target"

# --- rollout logs and cross-modal supervision (data/, modules/vision.py, trainers/cms.py) ---
CAMERA_COUNTER = (CAMERA, "counter")
"""Frame counter stamped by the camera (int64). On a log's step rows: the counter of the latest frame
received at that step, -1 before the first frame."""
CAMERA_DEPTH_U8 = (CAMERA, "depth_u8")
"""Depth frame quantised to uint8 for logs, ``[H, W]``; metres = value * the log's ``depth_scale``."""
RUN_TIME = (SENSORS, "run_time")
"""Seconds since the recording (run) began; strictly increasing over a log (float64)."""
CMS_PREDICTION = "cms_prediction"
"""Output of the vision module ``g_i`` in z-scored target units, ``[D]`` (targets in the model's order)."""
CMS_RUN = "cms_run"
"""Index of the run a CMS sample came from (int64): the buffer's run table maps it to a name."""
CMS_TIME = "cms_time"
"""Run time of a CMS sample's current frame [s] (float64)."""

# --- privileged values logged beside a collected rollout, for analysis only (trainers/collect.py) ---
PRIV_LOG = "priv_log"
"""Privileged simulator values that a collection may log beside each step row, for analysis only.
Nothing that labels or trains reads this group: CMS labels come from ``latent`` (``g_0``'s estimates)."""
PRIV_LOG_TERRAIN_NOW = (PRIV_LOG, "h_t")
"""The privileged ``h_t`` [m], 2 values (what ``g_0``'s ``gamma_t`` estimates)."""
PRIV_LOG_TERRAIN_AHEAD = (PRIV_LOG, "h_ahead")
"""The privileged ``h_{t+dt}`` [m], 2 values (what ``g_i``'s ``gamma_ahead`` predicts)."""
PRIV_LOG_TERRAIN_HEIGHT = (PRIV_LOG, "terrain_height")
"""Terrain height under the trunk [m], 1 value."""
PRIV_LOG_BASE_POS = (PRIV_LOG, "base_pos")
"""Trunk position in its world's frame [m], 3 values."""
PRIV_LOG_GAMMA_AHEAD = (PRIV_LOG, "gamma_ahead")
"""``delta(h_{t+dt})`` of a lookahead policy run on the privileged terrain ahead (analysis runs only), 1 value."""

# --- PPO stages (modules/policy.py, objectives/ppo.py, trainers/ppo.py) ----------------------
IMITATION_MASK = (PRIV, "imitation_mask")
"""bool ``[1]``: True on envs whose samples get the imitation term (released: fractal and up-stairs)."""
IMITATION = "imitation"
IMITATION_LOC = (IMITATION, "reference_loc")
"""Action mean of the frozen reference (flat-ground) policy on this sample, 12 values."""
