"""What an experiment is, what it is given and what it returns (``ispace experiment``).

An experiment (one module of this package) regenerates one of the paper's comparisons:
it builds runs of the loop (:meth:`Context.config`, :meth:`Context.runs`) or calls the
algorithms directly, writes its data (:meth:`Context.write_csv`) and plots in the paper's
layout (:meth:`Context.save_figure`), and returns a :class:`Result`: the claims it checked,
each with our figure beside the paper's, and the one line on whether we agree. The paper's
values appear only in the ``paper`` column of a claim, with their figure number; every
other number comes from the runs.

Seeds: a loop run of an experiment has the camera's Case 5 noise on and its start jittered
by the seed (:data:`CAMERA_NOISE`, :data:`START_JITTER`), so N seeds are N different runs.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from ispace_bringup.config import RunConfig

from ispace_experiments.run_pool import Summary, run_many

if TYPE_CHECKING:
    from matplotlib.figure import Figure

# The camera's sensor noise of every experiment run [grey levels] (paper Case 5 lighting
# aside, a real camera is never noise-free).
CAMERA_NOISE = 4.0
# Each seed moves the start by up to this [m] (uniform in a disc).
START_JITTER = 0.02


@dataclass(frozen=True)
class Claim:
    """One of the paper's claims checked against our runs.

    :param quantity: what is compared ('max error at 0.3 s [cm]').
    :param ours: our figure, as measured (mean and spread where there are seeds).
    :param paper: the paper's figure or statement.
    :param figure: where the paper gives it ('Fig. 19').
    :param agrees: whether ours supports the paper's claim; None: not comparable.
    """

    quantity: str
    ours: str
    paper: str
    figure: str
    agrees: bool | None


@dataclass(frozen=True)
class Table:
    """A table of the experiment's figures for the report (one row per condition)."""

    title: str
    rows: Sequence[Mapping[str, Any]]


@dataclass(frozen=True)
class Result:
    """What an experiment found.

    :param claims: the paper's claims, each with our figure beside it.
    :param summary: the one line on the agreement, without its verdict word (the
        verdict, 'Agrees', 'Partly agrees' or 'Disagrees', follows from the claims).
    :param tables: the experiment's own tables (means and spreads per condition).
    :param figures: the PNG files written, relative to the experiment's folder.
    :param data: the CSV files written, relative to the experiment's folder.
    :param notes: anything a reader needs to read the figures (method, deviations).
    """

    claims: Sequence[Claim]
    summary: str
    tables: Sequence[Table] = ()
    figures: Sequence[str] = ()
    data: Sequence[str] = ()
    notes: str = ''

    @property
    def verdict(self) -> str:
        """'Agrees', 'Partly agrees' or 'Disagrees', from the comparable claims."""
        votes = [c.agrees for c in self.claims if c.agrees is not None]
        if votes and all(votes):
            return 'Agrees'
        if any(votes):
            return 'Partly agrees'
        return 'Disagrees' if votes else 'Not comparable'


@dataclass(frozen=True)
class Experiment:
    """One of the paper's comparisons.

    :param name: the command-line name (``ispace experiment NAME``).
    :param figures: the paper's figures or equations it regenerates ('Figs. 11-14').
    :param title: one line on what it measures.
    :param run: the experiment itself.
    """

    name: str
    figures: str
    title: str
    run: Callable[[Context], Result]


@dataclass
class Context:
    """What an experiment is given: its folder, seeds, mode and the run pool.

    :param out: the experiment's own folder (created).
    :param seeds: the seeds of each condition's runs.
    :param quick: the short version (few conditions, one seed): within 2 minutes.
    :param workers: runs at once.
    """

    name: str
    out: Path
    seeds: Sequence[int]
    quick: bool
    workers: int
    log: Callable[[str], None] = print
    started: float = field(default_factory=time.monotonic)
    runs_done: int = 0

    def config(self, label: str, *, seed: int, **options: Any) -> RunConfig:
        """A run of this experiment: Case 5 noise, the seed's start jitter, its own folder.

        :param label: the run's folder under ``out/runs`` (unique within the experiment).
        :param options: any other :class:`RunConfig` field (world, nc, delays, ...).
        """
        base = RunConfig(camera_noise=CAMERA_NOISE, start_jitter=START_JITTER, seed=seed,
                         out=self.out / 'runs' / label, overwrite=True)
        return replace(base, **options)

    def runs(self, configs: Sequence[RunConfig]) -> list[Summary]:
        """The summaries of ``configs`` (in their order), run ``workers`` at a time."""
        def progress(done: int, total: int, summary: Summary) -> None:
            self.log(f'{self.name}: run {done}/{total} {Path(summary["out"]).name}: '
                     f'{summary["reason"]}, max error {summary["max_error_cm"]} cm')

        summaries = run_many(configs, workers=self.workers, progress=progress)
        self.runs_done += len(summaries)
        return summaries

    def params_file(self, name: str, params: Mapping[str, Mapping[str, Any]]) -> Path:
        """A ROS 2 parameter file ``out/params/<name>.yaml`` for the runs' ``params_file``.

        :param params: node name pattern (``/camera``, ``/**/control``) -> its parameters.
        """
        import yaml

        folder = self.out / 'params'
        folder.mkdir(exist_ok=True)
        path = folder / f'{name}.yaml'
        path.write_text(yaml.safe_dump({node: {'ros__parameters': dict(values)}
                                        for node, values in params.items()}))
        return path

    def write_csv(self, filename: str, rows: Sequence[Mapping[str, Any]]) -> str:
        """Write ``rows`` (dicts with the same keys) to ``out/filename``; the file name."""
        path = self.out / filename
        with path.open('w', newline='') as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else [])
            writer.writeheader()
            writer.writerows(rows)
        return filename

    def save_figure(self, figure: Figure, filename: str) -> str:
        """Save a matplotlib figure as ``out/filename`` (PNG) and close it; the file name."""
        import matplotlib.pyplot as plt

        figure.savefig(self.out / filename, dpi=110, bbox_inches='tight')
        plt.close(figure)
        return filename


def mean_spread(values: Iterable[float], *, digits: int = 2) -> str:
    """'mean ± std (n)' of the finite values, or '-' when there are none."""
    v = np.array([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if len(v) == 0:
        return '-'
    if len(v) == 1:
        return f'{v[0]:.{digits}f}'
    return f'{v.mean():.{digits}f} ± {v.std(ddof=1):.{digits}f} (n={len(v)})'


def figure_axes(rows: int = 1, cols: int = 1, *, width: float = 6.0,
                height: float = 4.0) -> tuple[Figure, Any]:
    """A matplotlib figure (Agg, no display) and its axes, for an experiment's plot."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(rows, cols, figsize=(width * cols, height * rows), squeeze=False)
    return fig, axes if rows * cols > 1 else axes[0][0]
