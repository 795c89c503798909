"""``tb learner preview``: a simulated participant's plan, three writings and their images.

The writings are drawn from preview keys (``preview/<char>/<k>``) and do not change the learner
(no learning, nothing remembered), so a preview never disturbs a session.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from teachingbot_cli.learner.geometry import arc_length
from teachingbot_cli.learner.learner import SimulatedLearner, Writing


@dataclass(frozen=True)
class LearnerPreview:
    learner: SimulatedLearner
    char: str
    model: list[np.ndarray]
    plan: list[np.ndarray]
    writings: list[Writing]

    def to_json(self) -> dict[str, Any]:
        lr = self.learner
        dev = [np.linalg.norm(p - m, axis=1) for p, m in zip(self.plan, self.model, strict=True)]
        return {
            "participant": lr.participant_id,
            "level": lr.level,
            "seed": lr.seed,
            "char": self.char,
            "plan_deviation_mm": {"mean": round(1e3 * float(np.mean(np.concatenate(dev))), 3),
                                  "max": round(1e3 * float(np.max(np.concatenate(dev))), 3)},
            "writings": [
                {"duration_s": round(w.pen_path.duration, 3),
                 "pen_down_s": round(sum(float(s[-1, 0] - s[0, 0]) for s in w.pen_path.strokes), 3),
                 "samples": int(sum(len(s) for s in w.pen_path.strokes)),
                 "ink_fraction": round(float(np.mean(w.image < 128)), 4)}
                for w in self.writings
            ],
        }


def make_preview(learner: SimulatedLearner, char: str, n: int = 3) -> LearnerPreview:
    st = learner.character(char)
    writings = [learner.produce(char, f"preview/{char}/{k}") for k in range(n)]
    return LearnerPreview(learner, char, st.model, st.plan(), writings)


def save_figure(pv: LearnerPreview, path: str | os.PathLike[str]) -> None:
    """Top: plan vs the seen model, then each writing's pen path coloured by speed; bottom:
    the rendered images (what the study's image pipeline receives)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from teachingbot_cli.characters.figure import label, title_font

    page = pv.learner.page
    n = len(pv.writings)
    fig, axes = plt.subplots(2, n + 1, figsize=(3.2 * (n + 1), 6.6))
    lr = pv.learner

    def box(ax):
        ax.set_xlim(0, page.image_size)
        ax.set_ylim(page.image_size, 0)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])

    ax = axes[0, 0]
    for k, (m, p) in enumerate(zip(pv.model, pv.plan, strict=True)):
        mu, pu = page.to_pixels(m), page.to_pixels(p)
        ax.plot(mu[:, 0], mu[:, 1], "-", color="0.6", lw=4, solid_capstyle="round",
                label="model (medians)" if k == 0 else None)
        ax.plot(pu[:, 0], pu[:, 1], "-", color="C3", lw=1.5, label="plan" if k == 0 else None)
        ax.plot(pu[0, 0], pu[0, 1], "o", color="C3", ms=4)
    box(ax)
    ax.legend(loc="lower right", fontsize=7)
    font = title_font(pv.char)
    ax.set_title(f"{lr.participant_id} (level {lr.level}): plan of {label(pv.char, font)}",
                 fontsize=9, **font)
    for j, w in enumerate(pv.writings):
        ax = axes[0, j + 1]
        vmax = 0.0
        for s in w.pen_path.strokes:
            uv = page.to_pixels(s[:, 1:3])
            speed = np.linalg.norm(np.gradient(s[:, 1:3], s[:, 0], axis=0), axis=1) if len(s) > 1 \
                else np.zeros(len(s))
            vmax = max(vmax, float(speed.max()))
            sc = ax.scatter(uv[:, 0], uv[:, 1], c=speed, s=3, cmap="viridis", vmin=0,
                            vmax=max(vmax, 1e-6))
        box(ax)
        ax.set_title(f"writing {j + 1}: {w.pen_path.duration:.1f} s", fontsize=9)
        axes[1, j + 1].imshow(w.image, cmap="gray", vmin=0, vmax=255)
        axes[1, j + 1].set_title(f"image {j + 1} ({w.image.shape[0]}×{w.image.shape[1]})",
                                 fontsize=9)
        axes[1, j + 1].set_xticks([])
        axes[1, j + 1].set_yticks([])
    fig.colorbar(sc, ax=axes[0, 1:].tolist(), fraction=0.02, label="pen speed (m/s)")
    ax = axes[1, 0]
    ax.axis("off")
    p = lr.params
    lengths = [arc_length(m)[-1] for m in pv.model]
    text = "\n".join([
        f"seed {lr.seed}",
        f"strokes {len(pv.model)}, model length {1e3 * sum(lengths):.0f} mm",
        f"speed {p.motor.speed_m_s:g} m/s, pen-up {p.motor.pen_up_s:g} s",
        f"shape noise {p.motor.noise_shape_sd_frac:g} × length",
        f"hand K_h {p.hand.stiffness_n_m:g} N/m, B_h {p.hand.damping_ns_m:g} N·s/m",
        f"retention f {p.learning.retention:g}",
        f"engagement e₀ {p.learning.engagement_initial:g}",
        f"pen width {1e3 * p.render.pen_width_m:g} mm",
    ])
    ax.text(0.0, 1.0, text, va="top", ha="left", fontsize=8, family="monospace",
            transform=ax.transAxes)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
