"""Figures of simulated runs (`boundtrack plot`, `track --plot`), one or more runs per figure."""

from .run import FIGURES, run_figures, save_run_figures

__all__ = ["FIGURES", "run_figures", "save_run_figures"]
