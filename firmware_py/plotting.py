"""Headless matplotlib for the reports: figures saved into one folder and listed."""
from __future__ import annotations

import os


class FigureSink:
    def __init__(self, out_dir: str, dpi: int = 100):
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        self.plt, self.out_dir, self.dpi = plt, out_dir, dpi
        self.written: list = []
        os.makedirs(out_dir, exist_ok=True)

    def save(self, fig, name: str) -> None:
        fig.tight_layout()
        fig.savefig(os.path.join(self.out_dir, name), dpi=self.dpi)
        self.plt.close(fig)
        self.written.append(name)


def state_timeline(plt, ax, rows: list, colours: dict) -> None:
    """Horizontal bars per row: rows = [(label, [(t_start_s, t_end_s, state), ...])]; one colour per
    state with a legend below, so states only milliseconds long do not pile up their labels."""
    for i, (_, spans) in enumerate(rows):
        for t0, t1, state in spans:
            ax.barh(i, t1 - t0, left=t0, color=colours.get(state, "C7"))
    ax.set_yticks(range(len(rows)), [label for label, _ in rows])
    seen = [s for s in colours if any(st == s for _, spans in rows for _, _, st in spans)]
    ax.legend(handles=[plt.Rectangle((0, 0), 1, 1, color=colours[s]) for s in seen], labels=seen,
              fontsize=7, ncol=len(seen) or 1, loc="upper center", bbox_to_anchor=(0.5, -0.7))
