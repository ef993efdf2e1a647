# Unitree A1 (torchloco/robots/a1.py). Another quadruped: robot: {base: a1, urdf: /path/robot.urdf,
# joint_names: [...], foot_links: [...], default_joint_q: [...]}.
robot: a1
