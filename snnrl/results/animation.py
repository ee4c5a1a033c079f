"""Views of the agent at work, from the recordings of snnrl.results.episode: whole episodes as
GIFs, the scene beside the spikes of each control step and the actions so far
(`save_gif`), and the spike figure of snnrl.results.raster (`fig_spikes`); a run makes
them with snnrl.run.outputs.write_views, the command line (snnrl.animate) for any checkpoint
on any placement.

Drawn on matplotlib's Agg canvas (no pyplot). The GIF is written by Pillow, which
matplotlib itself depends on, with one palette for every frame: a frame then differs
from the one before only where the scene, the spikes or the trace moved, and Pillow
stores only that.
"""

import io
import os
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from snnrl.experiments import trial_rng
from snnrl.placements import jitter
from snnrl.results.episode import acting_steps, group_edges, layer_names, neuron_order, outcome, raster
from snnrl.results.figures import style
from snnrl.results.raster import ACTION_COLOURS, ACTION_NAMES
from snnrl.files import write_atomic
from snnrl.scene import draw_frame, move_frame
from snnrl.tasks import task_of
from snnrl.world import CONTROL_DT

GIF_SIZE = (800, 420)            # pixels
HOLD_FIRST, HOLD_LAST = 0.5, 1.0  # s, the first and the last frame stay this long
MAX_FRAMES = 80                  # a run's GIFs show every k-th control step beyond this (frame_step)


def groups_text(layer, n_layers, n, act_dim):
    """How a strip's neurons are ordered (episode.neuron_order, episode.group_edges)."""
    if layer == 0:
        return ": each observation's + then - neuron"
    if group_edges(layer, n_layers, n, act_dim):
        return f": a population of {n // act_dim} per action"
    return ", by rate over the episode"


# ---- the animation ----------------------------------------------------------------------

class EpisodeAnimation:
    """The GIF's frames of a record: the scene on the left; on the right, for a spiking
    actor, each layer's spikes of the current control step as a strip (neurons across,
    in the order of fig_spikes; timesteps 1..T down) with the layer's rate in that step
    beside it, above the actions so far; for a deep actor the actions alone.

    The figure is drawn once (again when a chained episode changes phase); each frame
    draws only what moves over that background (matplotlib's blitting)."""

    def __init__(self, record, every=1, size=GIF_SIZE, dpi=100):
        self.record, self.n, self.every = record, len(record["frames"]), every
        self.fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.scene = self.fig.add_axes((0.0, 0.0, 0.48, 0.93))
        self.scene.set_frame_on(False)
        self.parts = draw_frame(self.scene, record["start"], record["goal"], path=record["path"][:1])
        self.moving = [self.parts[k] for k in ("arm", "carriage", "path", "box")] \
            + self.parts["gripper"] + [self.parts["linkage"], self.parts["grasp"]]
        self.heading = self.fig.text(0.01, 0.975, "", fontsize=9, va="top")
        self.clock = self.fig.text(0.99, 0.975, "", fontsize=9, va="top", ha="right")
        self.outcome = self.fig.text(0.01, 0.925, "", fontsize=9, va="top", weight="bold")
        if every > 1:
            rate = 1 / (every * CONTROL_DT)
            self.fig.text(0.01, 0.01, f"one frame per {every} control steps ({rate:.3g} frames/s), "
                          "played in real time", fontsize=7, color="0.4")
        spiking = [k for k, s in enumerate(record["spikes"]) if s is not None]
        self.strips = self._draw_strips(spiking) if spiking else []
        self._draw_trace(0.31 if spiking else 0.86, spiking)
        self.moving += [self.clock, self.outcome, self.cursor] + self.lines
        for artist in self.moving:
            artist.set_animated(True)    # left out of the background, drawn per frame
        self.phase, self.separators = None, []

    def _draw_trace(self, top, spiking):
        ax = self.fig.add_axes((0.56, 0.09, 0.42, top - 0.09))
        actions = self.record["actions"]
        self.lines = [ax.plot([], [], color=ACTION_COLOURS[i], lw=1.3, drawstyle="steps-post",
                              label=ACTION_NAMES[i])[0] for i in range(actions.shape[1])]
        for phase, colour in (("grasp", "0.85"), ("transfer", "#e3f1e0")):
            steps = [k for k, p in enumerate(self.record["phases"]) if p == phase]
            if steps and task_of(self.record["task"]).chain:
                ax.axvspan(steps[0] * CONTROL_DT, (steps[-1] + 1) * CONTROL_DT, color=colour, lw=0)
        self.cursor = ax.axvline(0, color="k", lw=0.6)
        ax.set_xlim(0, self.n * CONTROL_DT)
        ax.set_ylim(-1.1, 1.1)
        ax.set_xlabel("time (s)", fontsize=7, labelpad=1)
        ax.set_ylabel("action", fontsize=7, labelpad=1)
        ax.tick_params(labelsize=6, pad=1)
        note = "; grey: grasp, green: transfer" if task_of(self.record["task"]).chain else ""
        ax.legend(title=("actions so far" if spiking else "actions of the deep actor (no spikes)") + note,
                  loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=len(self.lines), alignment="left",
                  fontsize=6.5, title_fontsize=6.5, handlelength=1.2, borderpad=0.1, borderaxespad=0.1,
                  frameon=False)

    def _draw_strips(self, spiking):
        """Per layer a strip, refilled each step, and a bar of its rate in the step."""
        first = self.record["spikes"][spiking[0]]
        n_layers, T = len(first), first[0].shape[0]
        self.orders = {}
        for phase in {self.record["phases"][k] for k in spiking}:
            steps, _ = acting_steps(self.record, phase)
            self.orders[phase] = [neuron_order(raster(self.record, l, steps), l, n_layers)
                                  for l in range(n_layers)]
        strips, height = [], 0.52 / n_layers
        for l, name in enumerate(layer_names(n_layers)):
            y = 0.91 - (l + 1) * height + 0.25 * height
            ax = self.fig.add_axes((0.56, y, 0.37, 0.66 * height))
            image = ax.imshow(np.zeros((T, 1)), aspect="auto", cmap="Greys", vmin=0, vmax=1,
                              interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([0, T - 1], ["1", str(T)], fontsize=5)
            ax.tick_params(pad=1, length=2)
            label = ax.text(0, 1.03, name, transform=ax.transAxes, fontsize=6.5, va="bottom")
            gauge = self.fig.add_axes((0.94, y, 0.04, 0.66 * height), xlim=(0, 1), xticks=[], yticks=[])
            bar = gauge.barh(0, 0, height=1.0, color="tab:red")[0]
            gauge.set_ylim(-0.5, 0.5)
            strips.append((image, label, name, bar))
            self.moving += [image, bar]
        self.fig.text(0.56, 0.925, f"spikes in this control step: neurons across, timesteps 1-{T} down",
                      fontsize=6.5, va="bottom", color="0.3")
        self.fig.text(0.96, 0.925, "rate", fontsize=6.5, ha="center", va="bottom", color="tab:red")
        return strips

    def _set_phase(self, phase):
        """Labels of the acting phase, and the background drawn anew with them."""
        self.phase = phase
        r = self.record
        now = f": {phase}" if task_of(r["task"]).chain else ""
        self.heading.set_text(f"{style(r['agent'])[1]}, {r['task']} episode{now}")
        spikes = next((r["spikes"][k] for k, p in enumerate(r["phases"]) if p == phase), None)
        for line in self.separators:
            line.remove()
            self.moving.remove(line)
        self.separators = []
        for l, (image, label, name, _) in enumerate(self.strips):
            if spikes is None:
                label.set_text(f"{name}: " + ("no actor in the scripted grasp" if phase == "grasp"
                                              else f"the {phase} actor is deep, no spikes"))
                continue
            n = spikes[l].shape[1]
            label.set_text(f"{name}, {n} neurons" + groups_text(l, len(spikes), n, r["actions"].shape[1]))
            for x in group_edges(l, len(spikes), n, r["actions"].shape[1]):
                line = image.axes.axvline(x, color="tab:red", lw=0.8, animated=True)  # over the image
                self.separators.append(line)
                self.moving.append(line)
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)

    def indices(self):
        """The steps shown, one per `every` control steps, the last one included."""
        return list(range((self.n - 1) % self.every, self.n, self.every))

    def frame(self, i):
        """RGB uint8 (H, W, 3) of the episode after control step i (0-based)."""
        r = self.record
        if r["phases"][i] != self.phase:
            self._set_phase(r["phases"][i])
        move_frame(self.parts, r["frames"][i], r["path"][: i + 2])
        t = np.arange(i + 2) * CONTROL_DT
        for line, a in zip(self.lines, r["actions"][: i + 1].T):
            line.set_data(t, np.append(a, a[-1]))
        self.cursor.set_xdata([t[-1], t[-1]])
        self.clock.set_text(f"t = {t[-1]:.2f} s, step {i + 1}/{self.n}")
        self.outcome.set_text(outcome(r) if i == self.n - 1 else "")
        self.outcome.set_color("tab:green" if r["success"] else "tab:red")
        self._show_spikes(r["spikes"][i])
        self.canvas.restore_region(self.background)
        for artist in self.moving:
            self.fig.draw_artist(artist)
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()

    def _show_spikes(self, spikes):
        for l, (image, _, _, bar) in enumerate(self.strips):
            if spikes is None:                          # the scripted grasp: no actor acts
                image.set_data(np.zeros_like(image.get_array()))
                bar.set_width(0)
                continue
            s = spikes[l][:, self.orders[self.phase][l]]   # [T, n], neurons in fig_spikes' order
            image.set_data(s)
            image.set_extent((-0.5, s.shape[1] - 0.5, s.shape[0] - 0.5, -0.5))
            bar.set_width(s.mean())

    def to_pixel(self, xy):
        """(column, row) of the scene's point xy (m) in a frame."""
        x, y = self.scene.transData.transform(xy)
        return int(round(x)), int(round(self.fig.bbox.height - y))


def save_gif(record, path, every=1):
    """The record as a GIF, one frame per `every` control steps, played in real time
    (20 / every frames per second; the first and last frames held HOLD_FIRST, HOLD_LAST s).
    Returns the path."""
    animation = EpisodeAnimation(record, every)
    indices = animation.indices()
    sample = [indices[0], indices[len(indices) // 2], indices[-1]]
    palette = Image.fromarray(np.concatenate([animation.frame(i) for i in sample])).quantize(
        255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    frames = [Image.fromarray(animation.frame(i)).quantize(palette=palette, dither=Image.Dither.NONE)
              for i in indices]
    step_ms = int(round(1000 * every * CONTROL_DT))
    durations = [step_ms] * len(frames)
    durations[0] = max(step_ms, int(1000 * HOLD_FIRST))
    durations[-1] = max(step_ms, int(1000 * HOLD_LAST))
    buffer = io.BytesIO()
    frames[0].save(buffer, format="GIF", save_all=True, append_images=frames[1:],
                   duration=durations, loop=0)   # Pillow stores a frame's unchanged pixels as transparent
    write_atomic(path, buffer.getvalue())
    return os.fspath(path)


# ---- the views of a run -------------------------------------------------------------------

def frame_step(record):
    """The least k that shows the episode in at most MAX_FRAMES frames, one per k steps."""
    return -(-len(record["frames"]) // MAX_FRAMES)


def view_options(task, seed=0):
    """The first evaluation placement as evaluate(seed) (or evaluate_chained) jitters its
    first trial: the views show the episode the evaluation's first trial runs."""
    return jitter(task_of(task).evaluation[0], trial_rng(task, seed))
