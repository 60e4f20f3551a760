"""Contact sheets: stick-figure strips of poses over a few beats (matplotlib, PNG)."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from core.motion.skeleton import PARENTS

LEFT = {1, 4, 7, 10, 13, 16, 18, 20}
RIGHT = {2, 5, 8, 11, 14, 17, 19, 21}


def _draw(ax, joints: np.ndarray, dx: float, view: str, alpha: float = 1.0) -> None:
    h = 0 if view == "front" else 2
    for j, p in enumerate(PARENTS):
        if p < 0:
            continue
        col = "tab:red" if j in LEFT else ("tab:blue" if j in RIGHT else "k")
        xs = [joints[p, h] + dx, joints[j, h] + dx]
        ax.plot(xs, [joints[p, 1], joints[j, 1]], color=col, lw=1.6, alpha=alpha, solid_capstyle="round")
    ax.add_patch(__import__("matplotlib").patches.Circle(
        (joints[15, h] + dx, joints[15, 1] + 0.06), 0.07, fill=False, lw=1.4))


def contact_sheet(joints: np.ndarray, beats: np.ndarray, out: str | Path, title: str = "", n_beats: int = 8,
                  start_beat: int | None = None, downbeats: np.ndarray | None = None) -> Path:
    """Poses on every half beat of ``n_beats`` beats: front view (viewer facing the dancer)
    above, side view below; beat poses drawn bold, half-beat poses light."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    beats = np.asarray(beats)
    if start_beat is None:
        start_beat = 0
        if downbeats is not None and len(downbeats):
            cand = np.searchsorted(beats, downbeats[min(1, len(downbeats) - 1)])
            start_beat = int(min(cand, max(len(beats) - n_beats - 1, 0)))
    bsel = beats[start_beat:start_beat + n_beats + 1]
    frames = []
    for i in range(len(bsel) - 1):
        frames += [int(bsel[i]), int((bsel[i] + bsel[i + 1]) // 2)]
    frames.append(int(bsel[-1]))
    frames = [f for f in frames if f < len(joints)]
    J = joints[frames] - np.array([joints[frames][:, 0, 0].mean(), 0.0, joints[frames][:, 0, 2].mean()])
    step = 0.75
    fig, axes = plt.subplots(2, 1, figsize=(max(6, 0.62 * len(frames)), 5.2))
    for row, view in enumerate(("front", "side")):
        ax = axes[row]
        for i, f in enumerate(frames):
            _draw(ax, J[i], i * step, view, alpha=1.0 if i % 2 == 0 else 0.45)
            if row == 0:
                ax.text(i * step, -0.12, ("beat %d" % (start_beat + i // 2)) if i % 2 == 0 else "+", ha="center",
                        fontsize=7)
        _floor_axis(ax, len(frames), step,
                    ("front view  " if view == "front" else "side view (facing right)  ") + (title if row == 0 else ""))
    return _save(fig, out, 90)


def _floor_axis(ax, n_poses: int, step: float, title: str) -> None:
    """The floor line, equal axes around ``n_poses`` poses ``step`` apart, the title."""
    ax.axhline(0, color="0.6", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlim(-0.6, (n_poses - 1) * step + 0.6)
    ax.set_ylim(-0.2, 2.1)
    ax.axis("off")
    ax.set_title(title, fontsize=9, loc="left")


def _save(fig, out: str | Path, dpi: int) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def corpus_sheets(data_dir: str | Path, out_dir: str | Path, n_beats: int = 8) -> dict[str, Any]:
    """One sheet per style of a corpus (the first clip of each style, by id)."""
    from core.motion.io import load_motion

    from core.data.index import corpus_clips

    data_dir, out_dir = Path(data_dir), Path(out_dir)
    done: dict[str, str] = {}
    for clip in sorted(corpus_clips(data_dir, None, require_audio=False), key=lambda c: c.id):
        st = clip.entry.get("style", "unknown")
        if st in done:
            continue
        m = load_motion(clip.motion)
        if m.beats is None or len(m.beats) < n_beats + 2:
            continue
        moves = ", ".join(sorted({x["move"] for x in m.meta.get("moves", [])})[:6])
        p = contact_sheet(m.joints, m.beats, out_dir / f"sheet_{st}.png", f"{st} — {clip.id} — {moves}",
                          n_beats=n_beats, downbeats=m.downbeats)
        done[st] = str(p)
    if not done:
        raise ValueError(f"{data_dir}: no clip with enough beats for a contact sheet")
    return {"sheets": done}


def side_by_side_sheet(rows: list[tuple[str, np.ndarray, np.ndarray]], out: str | Path, n_beats: int = 8,
                       skip_beats: int = 4) -> Path:
    """One front-view strip per row (label, joints, beat frames), poses on every half beat of
    ``n_beats`` beats after the first ``skip_beats``: sets of dance side by side, one sheet."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not rows:
        raise ValueError("side_by_side_sheet needs at least one row")
    step = 0.75
    n = 2 * n_beats + 1
    fig, axes = plt.subplots(len(rows), 1, figsize=(max(6, 0.62 * n), 2.5 * len(rows)), squeeze=False)
    for ax, (label, joints, beats) in zip(axes[:, 0], rows):
        b = np.asarray(beats, dtype=np.int64)
        b = b[b < len(joints)][skip_beats:skip_beats + n_beats + 1]
        frames = [int(x) for i in range(len(b) - 1) for x in (b[i], (b[i] + b[i + 1]) // 2)] + [int(b[-1])] if len(b) > 1 else []
        if frames:
            J = joints[frames] - np.array([joints[frames][:, 0, 0].mean(), 0.0, joints[frames][:, 0, 2].mean()])
            for i in range(len(frames)):
                _draw(ax, J[i], i * step, "front", alpha=1.0 if i % 2 == 0 else 0.45)
        _floor_axis(ax, n, step, label)
    return _save(fig, out, 80)
