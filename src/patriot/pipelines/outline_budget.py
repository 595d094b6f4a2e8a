"""How a time step's outline searches (:mod:`patriot.pipelines.outline`) share the step's work:
in stages, on a thread pool, within a budget of fits and of wall seconds.

Each aircraft's search is a generator of :class:`Stage` requests: it yields the stage it would run
next (its kind, in :data:`STAGE_ORDER`, and the fits it takes) and is sent True to run it or False
to stop there. The stages of every search are run kind by kind, in :data:`STAGE_ORDER`: every
aircraft's fit from its own pose before any aircraft's retries, the cheap retries (the other wing
state, the prediction, the small turns) before the expensive ones (the slide along the camera ray,
the heading sweep). Within a kind, searches are granted their stage in priority order while the
fit budget holds it, and the granted stages run on the pool. The fit budget is spent the same way
whatever the number of workers (each stage's fits are known before it runs), so a step refined
with a fit budget on one worker or on several gives the same poses; a wall-second budget depends on
the machine's speed and load, and so does what it cuts.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Generator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

from patriot.records import DeckPose

STAGE_ORDER = ("own", "other_wings", "prior", "turns", "slide", "sweep")


@dataclass(frozen=True)
class Stage:
    """One stage of an aircraft's outline search: ``kind`` (one of :data:`STAGE_ORDER`) and the
    ``fits`` it runs (a fit: the search from one start pose)."""

    kind: str
    fits: int


Search = Generator[Stage, bool, DeckPose]


@dataclass
class OutlineWork:
    """What a time step's outline refinement did.

    fits: fits run (each the search from one start pose); aircraft: aircraft searched (with at least
    one camera view); cut: those whose search the budget stopped after some stages (what they had
    found settles the pose); unrefined: those the budget stopped before any fit (the solver's
    pose stands); unexplained: aircraft poses not searched, their keypoints explained by no type and
    no track near (:meth:`patriot.pipelines.outline.OutlineRefiner.answers_to_nothing`); held:
    tracked aircraft whose search was held to its narrow fits, their wide search having found
    nothing where they stand (:mod:`patriot.pipelines.outline_search_memory`); stages_cut:
    per stage kind, the searches stopped before it; seconds: wall time."""

    fits: int = 0
    aircraft: int = 0
    cut: int = 0
    unrefined: int = 0
    unexplained: int = 0
    held: int = 0
    stages_cut: dict[str, int] = field(default_factory=dict)
    seconds: float = 0.0


class StepBudget:
    """The fits and the wall time left to a time step: ``max_fits`` (None: no bound) and
    ``budget_s`` seconds from ``start`` (a ``time.perf_counter()`` reading; None: no bound)."""

    def __init__(self, max_fits: int | None, budget_s: float | None, start: float):
        self.fits_left = max_fits
        self.deadline = None if budget_s is None else start + budget_s

    def out_of_time(self) -> bool:
        return self.deadline is not None and time.perf_counter() >= self.deadline

    def take(self, fits: int) -> bool:
        """Whether a stage of ``fits`` fits may run; if so they are spent."""
        if self.out_of_time() or (self.fits_left is not None and fits > self.fits_left):
            return False
        if self.fits_left is not None:
            self.fits_left -= fits
        return True


class _Running:
    """One aircraft's search and where it stands: its next stage, or its pose once it ended."""

    def __init__(self, search: Search):
        self.search = search
        self.next: Stage | None = next(search)
        self.result: DeckPose | None = None
        self.ran_any = False

    def send(self, go: bool) -> None:
        try:
            self.next = self.search.send(go)
        except StopIteration as stop:
            self.next, self.result = None, stop.value


def run_searches(
    searches: Sequence[Search], budget: StepBudget, workers: int, work: OutlineWork
) -> list[DeckPose]:
    """Run ``searches`` (in priority order, first first) stage kind by stage kind within
    ``budget`` on ``workers`` threads (1: in this thread); their poses, in the same order. A search
    denied a stage (the fits left do not hold it, or the time is up when it is granted or when it
    would start) is sent False and returns what it settled on. Counts go to ``work``."""
    running = [_Running(search) for search in searches]
    work.aircraft += len(running)
    counting = threading.Lock()
    pool = ThreadPoolExecutor(workers) if workers > 1 else None
    try:
        for kind in STAGE_ORDER:
            asking = [r for r in running if r.next is not None and r.next.kind == kind]
            granted = []
            for r in asking:
                if budget.take(r.next.fits):  # type: ignore[union-attr]
                    granted.append(r)
                else:
                    _deny(r, kind, work, counting)

            def advance(r: _Running, kind: str = kind) -> None:
                if budget.out_of_time():  # granted, but the time ran out before it started
                    _deny(r, kind, work, counting)
                    return
                with counting:
                    work.fits += r.next.fits  # type: ignore[union-attr]
                r.ran_any = True
                r.send(True)

            if pool is None:
                for r in granted:
                    advance(r)
            else:
                list(pool.map(advance, granted))
            leftover = [r for r in running if r.next is not None and r.next.kind == kind]
            if leftover:
                raise AssertionError(f"an outline search asked for a second {kind!r} stage")
        if any(r.next is not None for r in running):
            raise AssertionError("an outline search asked for a stage out of STAGE_ORDER")
    finally:
        if pool is not None:
            pool.shutdown()
    results = [r.result for r in running]
    if any(result is None for result in results):
        raise AssertionError("an outline search ended without a pose")
    return results  # type: ignore[return-value]


def _deny(r: _Running, kind: str, work: OutlineWork, counting: threading.Lock) -> None:
    """Stop ``r``'s search before its ``kind`` stage, and count it."""
    with counting:
        work.stages_cut[kind] = work.stages_cut.get(kind, 0) + 1
        if r.ran_any:
            work.cut += 1
        else:
            work.unrefined += 1
    r.send(False)
    if r.next is not None:
        raise AssertionError("an outline search went on after it was denied a stage")
