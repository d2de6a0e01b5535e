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
