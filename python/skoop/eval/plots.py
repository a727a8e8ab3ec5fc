"""PNG figures (matplotlib, headless): rear-leg joint angles, Koopman
eigenvalues on the unit circle, reward curves with seed bands."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only; no display needed
    import matplotlib.pyplot as plt

    return plt


# line plots need few colours: a 64-colour palette PNG is about a quarter of the RGBA one's
# bytes, which counts where reports are kept in the repository
PALETTE_COLOURS = 64


def _save(fig, path: Path) -> Path:
    import io

    from PIL import Image  # matplotlib's own dependency

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    _pyplot().close(fig)
    image = Image.open(buf).convert("RGB")
    image.quantize(colors=PALETTE_COLOURS, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)
    return path


def joint_angles(
    traces: np.ndarray, names: list[str], dt: float, window: tuple[int, int], path: Path, title: str
) -> Path:
    """Rear-leg joint angles over time, left against right, one panel per joint kind."""
    plt = _pyplot()
    kinds = list(dict.fromkeys(n.split("_", 1)[1] for n in names))  # in order of appearance
    fig, axes = plt.subplots(len(kinds), 1, figsize=(8, 2.6 * len(kinds)), sharex=True, squeeze=False)
    t = np.arange(traces.shape[0]) * dt
    label = {"thigh": "hip pitch (thigh)", "calf": "knee (calf)"}
    for ax, kind in zip(axes[:, 0], kinds, strict=True):
        for leg, style in (("RL", "-"), ("RR", "--")):
            ax.plot(
                t,
                np.degrees(traces[:, names.index(f"{leg}_{kind}")]),
                style,
                label=f"{leg} ({'left' if leg == 'RL' else 'right'})",
            )
        ax.axvspan(window[0] * dt, min(window[1], traces.shape[0]) * dt, color="0.9", zorder=0, label="metric window")
        ax.set_ylabel(f"{label.get(kind, kind)} [deg]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(title)
    return _save(fig, path)


def eigenvalues(series: list[tuple[str, np.ndarray]], path: Path, title: str) -> Path:
    """Eigenvalues of A in the complex plane with the unit circle, and a zoom
    on the neighbourhood of 1 where a learned Koopman spectrum crowds."""
    plt = _pyplot()
    fig, (full, zoom) = plt.subplots(1, 2, figsize=(10, 5.2))
    theta = np.linspace(0, 2 * np.pi, 2000)
    lim = max(1.1, max((float(np.abs(np.asarray(ev)).max()) * 1.05 for _, ev in series), default=1.1))
    for ax, (x0, x1, y0, y1) in ((full, (-lim, lim, -lim, lim)), (zoom, (0.8, max(1.1, lim), -0.2, 0.2))):
        ax.plot(np.cos(theta), np.sin(theta), color="0.4", lw=1, label="|λ| = 1")
        for label, ev in series:
            ev = np.asarray(ev)
            ax.scatter(ev.real, ev.imag, s=12, alpha=0.7, label=label)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_xlabel("Re λ")
        ax.set_ylabel("Im λ")
        ax.grid(alpha=0.3)
    full.legend(fontsize=8, loc="lower left")
    full.set_title("all eigenvalues", fontsize=10)
    zoom.set_title("near λ = 1", fontsize=10)
    fig.suptitle(title, fontsize=11)
    return _save(fig, path)


def curves_with_bands(
    curves: dict[str, list[tuple[np.ndarray, np.ndarray]]],
    path: Path,
    title: str,
    xlabel: str,
    ylabel: str,
    grid: bool = False,
) -> Path:
    """One line per label: the mean over its runs (seeds) on the steps all of
    them logged, with a +-1 std band; with `grid` (x values no two runs share,
    such as wall time), on 200 points of the span they all cover."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for label, runs in curves.items():
        if not runs:
            continue
        if grid:
            lo, hi = max(s[0] for s, _ in runs), min(s[-1] for s, _ in runs)
            common = np.linspace(lo, hi, 200) if hi > lo else np.zeros(0)
        else:
            common = runs[0][0]
            for steps, _ in runs[1:]:
                common = np.intersect1d(common, steps)
        if common.size == 0:
            continue
        values = np.stack([np.interp(common, s, v) for s, v in runs])
        mean, std = values.mean(axis=0), values.std(axis=0)
        line = ax.plot(common, mean, label=f"{label} (n={len(runs)})")[0]
        if len(runs) > 1:
            ax.fill_between(common, mean - std, mean + std, color=line.get_color(), alpha=0.2)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:  # runs too short to span a grid draw no line
        ax.legend(fontsize=8)
    ax.set_title(title)
    return _save(fig, path)
