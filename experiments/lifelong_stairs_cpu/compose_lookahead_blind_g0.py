"""pretrained:lookahead_stairs_15cm behind the g_0 of pretrained:blind_stairs_g0 as it is (no DAgger on the lookahead
policy; the two share mu and delta, so that g_0 estimates the latents the lookahead policy reads), exported.

    python experiments/lifelong_stairs_cpu/compose_lookahead_blind_g0.py OUT.pt
"""

import sys
from torchloco.deploy.export import export_policy
from torchloco.modules.adaptation import AdaptationConfig, make_adaptation_module
from torchloco.trainers.adaptation import _deployable
from torchloco.trainers.adaptation_start import g0_start
from torchloco.trainers.teacher import load_teacher

out = sys.argv[1]
teacher = load_teacher("pretrained:lookahead_stairs_15cm")
model = AdaptationConfig(history=50)
g0 = make_adaptation_module(model)
g0.load_state_dict(g0_start("pretrained:blind_stairs_g0", teacher, model))
source = {"stage": "adaptation", "teacher": teacher.source, "frames": 0, "g0_from": "pretrained:blind_stairs_g0"}
export_policy(
    _deployable(teacher, g0.eval()), out, actuation=teacher.actuation, commands=teacher.commands, source=source
)
print(out)
