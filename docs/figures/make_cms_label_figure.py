"""Draws docs/figures/cms_label.png: the distance-mode CMS label on a synthetic stop-and-go trajectory.

python docs/figures/make_cms_label_figure.py
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from torchloco import keys as K  # noqa: E402
from torchloco.data import LabelConfig, label_indices  # noqa: E402
from torchloco.data.synthetic import make_synthetic_log  # noqa: E402

log = make_synthetic_log("figure", seed=3, n_episodes=1, episode_s=8.0, stop_prob=1.0, height=8, width=8)
t = log.steps[K.RUN_TIME].numpy()
s = log.steps[K.ODOMETRY][:, 0].numpy()
gamma = log.steps[K.LATENT_GAMMA_NOW][:, 0].numpy()
j, _ = label_indices(log, LabelConfig(mode="distance", distance=0.15))
j = j.numpy()
ok = j >= 0
label = np.where(ok, gamma[np.clip(j, 0, None)], np.nan)
jt, _ = label_indices(log, LabelConfig(mode="time", shift=0.8))
jt = jt.numpy()
label_t = np.where(jt >= 0, gamma[np.clip(jt, 0, None)], np.nan)

fig, (a0, a1) = plt.subplots(2, 1, figsize=(6.4, 3.6), sharex=True, dpi=100)
a0.plot(t, s, color="k", lw=1)
a0.set_ylabel("travelled [m]")
i = int(np.argmax(t > 1.5))
a0.annotate("", xy=(t[j[i]], s[j[i]]), xytext=(t[i], s[i]), arrowprops=dict(arrowstyle="->", color="C1"))
a0.text(t[i], s[i] + 0.25, "i -> j(i): +0.15 m", color="C1", fontsize=8)
a1.plot(t, gamma, color="0.6", lw=1, label="gamma_t (proprioceptive, now)")
a1.plot(t, label, color="C1", lw=1.5, label="label, distance mode 0.15 m")
a1.plot(t, label_t, color="C0", lw=1, ls="--", label="label, time mode 0.8 s")
a1.set_xlabel("time [s]")
a1.set_ylabel("gamma")
a1.legend(fontsize=7, loc="upper left")
fig.suptitle("CMS label = gamma when the feet reach what the camera sees (synthetic)", fontsize=9)
fig.tight_layout()
out = Path(__file__).with_name("cms_label.png")
fig.savefig(out)
print(out)
