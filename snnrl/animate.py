"""Views of the agent at work, from the recordings of snnrl.episode: whole episodes as
GIFs, the scene beside the spikes of each control step and the actions so far
(`save_gif`), and the spike figure of snnrl.raster (`fig_spikes`). `write_views` makes
them for reproduce.py; the command line animates any checkpoint on any configuration:

    python -m snnrl.animate CHECKPOINT.npz [--task reach] [--box X Y [YAW]] [--start X Y]
                            [--goal X Y] [--transfer CHECKPOINT.npz] [--every N] --out episode.gif

Drawn on matplotlib's Agg canvas (no pyplot). The GIF is written by Pillow, which
matplotlib itself depends on, with one palette for every frame: a frame then differs
from the one before only where the scene, the spikes or the trace moved, and Pillow
stores only that.
"""

import argparse
import io
import os
import sys
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from snnrl.configs import EVAL_CONFIGS, jitter
from snnrl.episode import EPISODES, acting_steps, group_edges, layer_names, neuron_order, outcome, raster, \
    record_episode
from snnrl.experiments import actor_from_checkpoint, trial_rng
from snnrl.files import write_atomic
from snnrl.plots import AGENT_STYLE
from snnrl.raster import ACTION_COLOURS, ACTION_NAMES, fig_spikes
from snnrl.scene import draw_frame, move_frame
from snnrl.world import CONTROL_DT

GIF_SIZE = (800, 420)            # pixels
HOLD_FIRST, HOLD_LAST = 0.5, 1.0  # s, the first and the last frame stay this long
MAX_FRAMES = 80                  # write_views shows every k-th control step beyond this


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
            if steps and self.record["task"] == "chained":
                ax.axvspan(steps[0] * CONTROL_DT, (steps[-1] + 1) * CONTROL_DT, color=colour, lw=0)
        self.cursor = ax.axvline(0, color="k", lw=0.6)
        ax.set_xlim(0, self.n * CONTROL_DT)
        ax.set_ylim(-1.1, 1.1)
        ax.set_xlabel("time (s)", fontsize=7, labelpad=1)
        ax.set_ylabel("action", fontsize=7, labelpad=1)
        ax.tick_params(labelsize=6, pad=1)
        note = "; grey: grasp, green: transfer" if self.record["task"] == "chained" else ""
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
        now = f": {phase}" if r["task"] == "chained" else ""
        self.heading.set_text(f"{AGENT_STYLE[r['agent']][1]}, {r['task']} episode{now}")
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
    """The first evaluation configuration as evaluate(seed) (or evaluate_chained) jitters its
    first trial: the views show the episode the evaluation's first trial runs."""
    config = EVAL_CONFIGS["reach" if task == "chained" else task][0]
    return jitter(config, trial_rng(task, seed))


def load_checked(path, task, agent=None, rng=0):
    """The best-check actor of a checkpoint of `task` (and `agent`); ValueError otherwise."""
    actor, header = actor_from_checkpoint(path, rng=rng)
    meta = header["meta"]
    if meta["task"] != task or agent not in (None, meta["agent"]):
        raise ValueError(f"{path} is a {meta['task']} checkpoint of {meta['agent']}; "
                         f"{task}{f' of {agent}' if agent else ''} is needed here")
    return actor, meta["agent"]


def write_views(out_dir, reach_checkpoint=None, transfer_checkpoint=None, agent="hybrid", every=None):
    """fig_spikes.png (a spiking agent's reach) and episode_<task>_<agent>.gif for reach,
    transfer and the chained episode, each of the checkpoints that are given (the chained
    one needs both), on view_options(task, seed 0). The GIFs show every `every`-th control
    step; None: every one up to MAX_FRAMES frames, beyond that every 2nd, 3rd... (the GIF's
    heading says which). Returns the files written."""
    out = Path(out_dir)
    actors = {task: load_checked(path, task, agent)[0]
              for task, path in (("reach", reach_checkpoint), ("transfer", transfer_checkpoint)) if path}
    files = []
    for task in ("reach", "transfer", "chained"):
        if task == "chained" and len(actors) < 2 or task != "chained" and task not in actors:
            continue
        actor = actors["reach" if task == "chained" else task]
        record = record_episode(task, actor, view_options(task), actors.get("transfer"))
        if task == "reach" and record["spikes"][0] is not None:
            files.append(fig_spikes(record, out / "fig_spikes.png"))
        files.append(save_gif(record, out / f"episode_{task}_{agent}.gif", every or frame_step(record)))
    return files


# ---- the command line -----------------------------------------------------------------------

class Parser(argparse.ArgumentParser):
    def error(self, message):
        """Bad usage: one line and status 2."""
        self.exit(2, f"{self.prog}: error: {message}\n")


def parse_args(argv):
    parser = Parser(prog="python -m snnrl.animate", description="Animate a checkpoint's actor on "
                    "one configuration (a GIF), or draw its spikes (a .png).")
    parser.add_argument("checkpoint", help="a training checkpoint (checkpoints/<task>-<agent>-seed<s>.npz)")
    parser.add_argument("--task", choices=EPISODES, help="the episode (default: the checkpoint's task)")
    parser.add_argument("--box", type=float, nargs="+", metavar=("X", "Y"), help="box x y [yaw], m, rad")
    parser.add_argument("--start", type=float, nargs=2, metavar=("X", "Y"), help="grasp point start")
    parser.add_argument("--goal", type=float, nargs=2, metavar=("X", "Y"), help="goal (transfer, chained)")
    parser.add_argument("--transfer", metavar="CHECKPOINT", help="the transfer checkpoint (chained)")
    parser.add_argument("--every", type=int, help="one frame per N control steps, 20 / N Hz (default: "
                        f"1 up to {MAX_FRAMES} frames, then the least N that keeps to {MAX_FRAMES})")
    parser.add_argument("--out", required=True, help="episode.gif, or a .png for the spike figure")
    args = parser.parse_args(argv)
    if args.box is not None and len(args.box) not in (2, 3):
        parser.error(f"--box takes X Y or X Y YAW, got {' '.join(map(str, args.box))}")
    if args.every is not None and args.every < 1:
        parser.error(f"--every must be a positive integer, got {args.every}")
    if Path(args.out).suffix not in (".gif", ".png"):
        parser.error(f"--out must end in .gif or .png, got {args.out}")
    return parser, args


def run(args):
    """Record the episode and write it; returns the line to print."""
    actor, header = actor_from_checkpoint(args.checkpoint, rng=0)
    task = args.task or header["meta"]["task"]
    acting = "reach" if task == "chained" else task
    if header["meta"]["task"] != acting:
        raise ValueError(f"{args.checkpoint} is a {header['meta']['task']} checkpoint of "
                         f"{header['meta']['agent']}; {acting} is needed here")
    if task == "chained" and not args.transfer:
        raise ValueError("--task chained needs --transfer CHECKPOINT, a transfer checkpoint")
    transfer = load_checked(args.transfer, "transfer")[0] if task == "chained" else None
    if args.out.endswith(".png") and header["meta"]["agent"] != "hybrid":
        raise ValueError(f"a .png is the spike figure, which needs a spiking (hybrid) actor; "
                         f"{args.checkpoint} is {header['meta']['agent']}'s")
    if args.box is None:
        options = view_options(task)
    else:
        given = {"box": tuple(args.box) + (0.0,) * (3 - len(args.box)), "start": args.start, "goal": args.goal}
        options = {k: tuple(v) for k, v in given.items() if v is not None}
    record = record_episode(task, actor, options, transfer)
    if args.out.endswith(".png"):
        path = fig_spikes(record, args.out)
    else:
        path = save_gif(record, args.out, args.every or frame_step(record))
    return (f"{path}: {header['meta']['agent']} {task}, {len(record['frames'])} control steps, "
            f"{outcome(record)} ({os.path.getsize(path) / 1e3:.0f} kB)")


def main(argv=None):
    parser, args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        print(run(args))
    except (ValueError, RuntimeError) as err:   # UnreadableFile is a ValueError; RuntimeError: the grasp failed
        parser.error(str(err))
    except OSError as err:
        parser.exit(1, f"{parser.prog}: error: {err}\n")


if __name__ == "__main__":
    main()
