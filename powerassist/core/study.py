"""Declarative studies: a study declares its config, its compute step, its checks and its plots.

A study module holds one :class:`Study`::

    STUDY = Study(
        name="my_study", title="...", artefacts=("thesis Fig. 6.15",),
        config=MyConfig,        # a frozen dataclass with a ``quick()`` classmethod
        compute=compute,        # compute(cfg, options) -> Computed (metrics, series, notes)
        checks=CHECKS,          # {metric: Check}, or checks(cfg) -> {metric: Check}
        plot=plot,              # plot(results, out_dir) -> [file names]
    )
    run = STUDY.run             # run(config=None, quick=False, ...) -> Results

The checks table is the only home of each document value: the study's results carry it, the
report prints it and the tests iterate it (one test id per check). What the command line offers
a study comes from the declaration too (:attr:`Study.options`): ``--executor``/``--resume`` when
it ``sweeps``, ``--log`` when it ``logs``, and every field of its config dataclass declared with
``option(...)`` (``--plant``).

References
----------
Issue #13 part 4 (declarative studies).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from powerassist.core.results import Check, Results

#: Run-time options of a sweeping study (``--executor``, ``--resume``) and of a logging one.
SWEEP_OPTIONS = ("executor", "resume")
LOG_OPTIONS = ("log",)


def option(default, help: str = ""):
    """A config field that the command line may set (``--NAME``), e.g. ``plant = option("native")``."""
    return field(default=default, metadata={"cli_option": True, "help": help})


def config_options(config: type) -> tuple[str, ...]:
    """The fields of a config dataclass declared with :func:`option`."""
    return tuple(f.name for f in dataclasses.fields(config) if f.metadata.get("cli_option"))


@dataclass
class Computed:
    """What a study's compute step returns; :meth:`Study.run` adds the checks."""

    metrics: dict[str, Any]
    series: dict[str, dict] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class RunOptions:
    """Run-time options that are not part of a study's results.

    ``executor``, ``resume`` and ``work_dir`` (the sweep store's folder) for a study that sweeps
    (:func:`powerassist.core.sweep.run_sweep`); ``log`` (an open McapLog) for one that logs.
    """

    executor: str | None = None
    resume: bool = False
    work_dir: Path | None = None
    log: Any = None


@dataclass(frozen=True)
class Study:
    """A study's declaration: its config, compute step, checks table and plots."""

    name: str
    title: str
    artefacts: tuple[str, ...]
    config: type
    compute: Callable[[Any, RunOptions], Computed]
    checks: Mapping[str, Check] | Callable[[Any], Mapping[str, Check]]
    plot: Callable[[Results, Path], list[str]]
    sweeps: bool = False
    logs: bool = False

    def __post_init__(self):
        if not (dataclasses.is_dataclass(self.config) and isinstance(self.config, type)):
            raise TypeError(f"study {self.name!r}: config must be a dataclass type")
        if not callable(getattr(self.config, "quick", None)):
            raise TypeError(
                f"study {self.name!r}: {self.config.__name__} needs a quick() classmethod"
            )

    @property
    def options(self) -> tuple[str, ...]:
        """What the command line may pass to :meth:`run` (``executor``, ``log``, ``plant`` ...)."""
        return (
            (SWEEP_OPTIONS if self.sweeps else ())
            + (LOG_OPTIONS if self.logs else ())
            + config_options(self.config)
        )

    def make_config(self, config=None, quick: bool = False, **overrides):
        """``config``, else the quick or full default; ``overrides`` set :func:`option` fields."""
        cfg = config if config is not None else (self.config.quick() if quick else self.config())
        allowed = config_options(self.config)
        unknown = sorted(set(overrides) - set(allowed))
        if unknown:
            raise ValueError(
                f"study {self.name!r} has no option {unknown[0]!r}"
                f" (its options: {', '.join(allowed) or 'none'})"
            )
        given = {k: v for k, v in overrides.items() if v is not None}
        return dataclasses.replace(cfg, **given) if given else cfg

    def checks_for(self, cfg) -> dict[str, Check]:
        """The checks table for ``cfg`` (a callable table may depend on the config)."""
        table = self.checks(cfg) if callable(self.checks) else self.checks
        return dict(table)

    def run(
        self,
        config=None,
        quick: bool = False,
        *,
        executor: str | None = None,
        resume: bool = False,
        work_dir: Path | None = None,
        log=None,
        **overrides,
    ) -> Results:
        """Compute the study (pure: returns data; a sweep store in ``work_dir`` only)."""
        if not self.sweeps and (executor is not None or resume or work_dir is not None):
            raise ValueError(
                f"study {self.name!r} keeps no sweep (no executor, resume or work_dir)"
            )
        if not self.logs and log is not None:
            raise ValueError(f"study {self.name!r} has no single runs to log")
        cfg = self.make_config(config, quick, **overrides)
        out = self.compute(cfg, RunOptions(executor, resume, work_dir, log))
        return Results(
            self.name,
            self.title,
            out.metrics,
            self.checks_for(cfg),
            out.parameters,
            out.series,
            notes=out.notes,
        )


def describe_check(name: str, value: Any, check: Check) -> str:
    """One line naming a check, its document source and target, and the reproduced value."""
    target = "" if check.document is None else f" {check.document!r}"
    tol = "" if check.tolerance is None else f" (tolerance {check.tolerance:g})"
    return f"{name}: reproduced {value!r}, {check.source} says {check.comparison}{target}{tol}" + (
        f"; {check.note}" if check.note else ""
    )


def checked(table: Mapping[str, Check]) -> list[str]:
    """The names of the checks that give a verdict (all but ``"report"``)."""
    return [k for k, c in table.items() if c.comparison != "report"]


def study_options(module) -> tuple[str, ...]:
    """What the command line may pass to a study module's ``run``: its declaration's options."""
    spec = getattr(module, "STUDY", None)
    if not isinstance(spec, Study):
        raise TypeError(
            f"{module.__name__} declares no STUDY = Study(...) (powerassist.core.study); "
            "the CLI reads a study's options from its declaration"
        )
    return spec.options
