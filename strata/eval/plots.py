"""The quality-against-storage plot every evaluation writes: dynamic textures as a line, baselines as squares."""

from __future__ import annotations

from pathlib import Path

import matplotlib


def plot_psnr_vs_size(rows: list[dict], path: Path, title: str, size_key: str, xlabel: str,
                      log_x: bool = False) -> None:
    """PSNR of each row against ``row[size_key]``; rows whose method starts with "DT" form the line."""
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    dt = [r for r in rows if r["method"].startswith("DT")]
    ax.plot([r[size_key] for r in dt], [r["psnr"] for r in dt], "o-", label="dynamic texture")
    for r in dt:
        ax.annotate(r["method"][3:], (r[size_key], r["psnr"]), textcoords="offset points", xytext=(4, -10),
                    fontsize=7)
    for r in rows:
        if not r["method"].startswith("DT"):
            ax.plot(r[size_key], r["psnr"], "s", label=r["method"])
    if log_x:
        ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("held-out PSNR (dB)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, format="png", dpi=120)
    plt.close(fig)
