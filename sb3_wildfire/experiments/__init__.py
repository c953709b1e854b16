"""The paper's experiments as resumable sweeps: ``sb3-wildfire experiment NAME`` and ``sb3-wildfire plot NAME``.

:mod:`.sweeps` says what each sweep trains and scores, :mod:`.runner` runs its jobs (locks, a local pool of
processes, an Optuna grid over machines), :mod:`.results` tabulates them and :mod:`.figures` draws their
figures (:mod:`.curves` a run's learning curves, :mod:`.drawing` what the figures share). The names below are
importable from here.
"""

from sb3_wildfire.experiments.curves import plot_compare, plot_curves
from sb3_wildfire.experiments.figures import PLOTS, plot_algorithms, plot_drones, plot_guidance
from sb3_wildfire.experiments.results import load_results, summarize
from sb3_wildfire.experiments.runner import run_job, run_jobs, run_jobs_on_storage, update_counts
from sb3_wildfire.experiments.sweeps import (
    COMPARISON_SCENARIO,
    DRONE_SLOTS,
    EXPERIMENTS,
    FINAL_SEED,
    PAPER_TABLE_I,
    Job,
    compared_algos,
    jobs_for,
)

__all__ = [
    "COMPARISON_SCENARIO",
    "DRONE_SLOTS",
    "EXPERIMENTS",
    "FINAL_SEED",
    "PAPER_TABLE_I",
    "PLOTS",
    "Job",
    "compared_algos",
    "jobs_for",
    "load_results",
    "plot_algorithms",
    "plot_compare",
    "plot_curves",
    "plot_drones",
    "plot_guidance",
    "run_job",
    "run_jobs",
    "run_jobs_on_storage",
    "summarize",
    "update_counts",
]
