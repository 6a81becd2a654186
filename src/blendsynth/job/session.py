"""A warm session: the training characters read once, any number of sculpts solved against them.

    session = Session("sculpt.usd", ["a.usd", "b.usd", "c.usd"], SynthOptions())
    result = session.solve()                # reads the sculpt, composes, synthesizes the neutral
    result = session.solve(edited_points)   # warm: only what the edit touched is recomputed
    for shape in session.expressions(): ...
    session.write("out/New.usdc")            # the asset, as `blendsynth synth` writes it

What a session keeps between solves (``compose.Composer``, ``Synthesizer``'s
cache): the training characters and their expressions (read from USD once),
the descriptor features, the resampling of the surface (made on the mean of
the training neutrals, so it does not move while the sculpt is edited), the
regions' Gram matrices, the BP messages, the interpolation's factorization
while the same samples are trusted, and the integration factorizations (the
neutral's proximity term and the expressions' systems depend on the topology
and the characters only). A warm solve gives the composition a cold ``synth``
of the same sculpt gives, except where BP can reach labellings of equal
energy from its previous state (exact ties: e.g. spheres of several radii,
any blend of which is a sphere); the energy is then the same to rounding. With
the position term on, an edit that leaves the frame within the term's hold keeps
the last solve's frame (and the pruned search its candidates), so only the
samples it touched are fitted again; re-solving the sculpt just solved gives
that solve again (the cold solve's where it was solved cold or as a new sculpt).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from ..compose import Composer
from ..errors import InputError
from ..model import Composition, SynthesizedExpression, check_points
from ..options import JobOptions, RunFlags, SynthOptions
from .masks import read_lock, region_allowances
from .plan import SynthRequest
from .report import JobReport
from .run import Solved, run_job
from ..stage.load import attach_target, check_training_count, expression_memo_budget, prepare_training
from ..stage.files import reload_from_disk, stage_files
from ..stage.read import CharacterSource
from ..stage.refs import StageRef, time_code
from ..synthesize import Synthesizer
from ..threads import Factorizations, thread_count

#: How a quick (preview) result's expressions are made: blending the characters' offsets
#: directly needs no solve (about a third of the time of the screened transfer: decision 018).
PREVIEW_TRANSFER = "direct"
#: A character's weight must move by more than this somewhere to be reported as changed.
CHANGE_REPORT_THRESHOLD = 0.05


@dataclass(kw_only=True)
class SolveResult:
    """One solve of a session."""

    composition: Composition
    neutral: np.ndarray
    sculpt: np.ndarray
    seconds: float
    timings: Mapping[str, float] = field(default_factory=dict)
    changes: list[str] = field(default_factory=list)  # which characters gained or lost weight where
    #: True for a cold solve (``solve_exact``, the first solve): exactly what ``blendsynth synth``
    #: composes for this sculpt. False for a quick warm one (``solve()``), written as a preview.
    exact: bool = False


def weight_changes(
    names: Sequence[str], before: np.ndarray, after: np.ndarray, points: np.ndarray, threshold: float = CHANGE_REPORT_THRESHOLD
) -> list[str]:
    """One phrase per character whose weight moved by more than ``threshold`` somewhere:
    its largest gain or loss, on how many vertices, around where (the centroid of
    those vertices in the sculpt)."""
    out = []
    delta = after - before
    for k, name in enumerate(names):
        moved = np.abs(delta[:, k]) > threshold
        if not moved.any():
            continue
        d = delta[moved, k]
        peak = d[np.argmax(np.abs(d))]
        centre = points[moved].mean(axis=0)
        out.append(
            f"{name} {'+' if peak > 0 else ''}{peak:.2f} on {int(moved.sum()):,} vertices "
            f"around ({centre[0]:.3g}, {centre[1]:.3g}, {centre[2]:.3g})"
        )
    return out


class Session:
    """The training characters of one job, read once; the sculpt solved as often as it changes.

    target : the sculpt's stage (``file.usd`` or ``file.usd:/Prim``): its units
        are the session's, its layout the result's
    training : the training characters, as ``blendsynth synth --training`` takes them
    run : how the job runs (``RunFlags``): the frame read (``time``), ``strict`` for ``write``,
        ``max_memory`` and ``threads``, the shapes synthesized at once when expressions are
        streamed or written (None: ``threads.thread_count``'s default; the results do not depend on it)
    """

    def __init__(
        self,
        target: str,
        training: Sequence[str],
        options: SynthOptions = SynthOptions(),
        job: JobOptions = JobOptions(),
        run: RunFlags = RunFlags(),
        *,
        name: str | None = None,
    ):
        check_training_count(training)
        self.options, self.job, self.run, self.name = options, job, run, name
        self._time = time_code(run.time)
        self._ref = StageRef.parse(target)
        self._target = CharacterSource(self._ref, self._time, "target")
        chars = [CharacterSource(StageRef.parse(t), self._time, "character") for t in training]
        self.training = prepare_training(chars, self._target, convert_units=job.convert_units, memo_budget=expression_memo_budget())
        self.inputs = attach_target(self.training, self._target, expressions=job.expressions)
        self.characters = self.inputs.characters
        self.threads = thread_count(run.threads, self.characters.topology.n_points)
        self._composer = Composer(self.characters, options, region_allowances(self.inputs, job), threads=self.threads)
        self._lock = read_lock(self.inputs, job)  # read once: the previous result and its mask do not change
        self._cache = Factorizations()
        self.result: SolveResult | None = None

    # -- the sculpt ------------------------------------------------------------------------
    def watched_files(self, exclude: Iterable[str] = ()) -> list[str]:
        """The files whose saving changes the sculpt: its stage's layers on disk (their real
        paths), and the target's file as named (a link that may be pointed elsewhere);
        ``exclude``: files the session writes itself (an overlay the sculpt sublayers)."""
        skip = {os.path.realpath(p) for p in exclude}
        return sorted((set(stage_files(self._target.stage)) - skip) | {os.path.abspath(self._ref.file)})

    def close(self) -> None:
        """Let go of the stages (USD unmaps their files once nothing holds them): before the
        same files are opened again after they changed on disk."""
        import gc

        del self._target, self.inputs, self.training, self._composer  # (a closed session is not used again)
        self.result = None
        gc.collect()

    def training_files(self) -> list[str]:
        """The training characters' files on disk (a change to one means reading them again)."""
        return sorted({p for c in self.inputs.training for p in c.files})

    def training_changed(self) -> list[str]:
        """The training characters' files changed on disk since the session read them."""
        return sorted({p for c in self.inputs.training for p in c.changed_files()})

    def read_sculpt(self) -> np.ndarray:
        """Re-read the target stage from disk (every layer it uses) and return its points."""
        stage = self._target.stage
        reload_from_disk(stage, "the sculpt's layer")
        src = CharacterSource(self._ref, self._time, "target", stage=stage)
        inputs = attach_target(self.training, src, expressions=self.job.expressions)
        self._target = src
        self.inputs = inputs
        return inputs.target_points

    def solve_exact(self, sculpt: npt.ArrayLike | None = None) -> SolveResult:
        """The exact solve: what ``blendsynth synth`` composes for this sculpt, bit for bit
        (a cold labelling; everything that depends on the training set only is reused).
        ``write`` then writes the same bytes as ``synth`` with the same options."""
        return self.solve(sculpt, warm=False)

    def solve(self, sculpt: npt.ArrayLike | None = None, *, warm: bool = True) -> SolveResult:
        """Compose and synthesize the neutral for ``sculpt``: None re-reads the target
        stage (every layer it uses) from disk, an (n, 3) array is used as it is.

        warm : start from the previous solve (the default): the quick answer, for the
            moments while the sculpt changes. An edit's labelling starts from the last
            solve's messages, a new sculpt's (most costs changed) afresh; either can be
            another labelling than the exact one (``result.exact`` is False, and
            ``write`` marks the file as a preview). ``warm=False`` is ``solve_exact``.
        """
        t0 = time.perf_counter()
        points = self.read_sculpt() if sculpt is None else sculpt
        t_read = time.perf_counter() - t0
        points = check_points(points, self.characters.topology.n_points, "the sculpt")
        t = time.perf_counter()
        # the per-vertex residual (a primvar of the asset) is computed when written
        warm = warm and self.result is not None
        comp = self._composer.compose(points, warm=warm, locked=self._lock, residual=False)
        t_compose = time.perf_counter() - t
        t = time.perf_counter()
        neutral = Synthesizer(self.characters, comp, points, self.options, cache=self._cache).neutral()
        t_neutral = time.perf_counter() - t
        changes = (
            [] if self.result is None else weight_changes(self.characters.names, self.result.composition.weights, comp.weights, points)
        )
        self.result = SolveResult(
            composition=comp,
            neutral=neutral,
            sculpt=points,
            seconds=time.perf_counter() - t0,
            timings={
                "read": t_read,
                "compose": t_compose,
                "neutral": t_neutral,
                **{f"compose/{k}": v for k, v in comp.report.timings.items()},
            },
            changes=changes,
            exact=not warm,
        )
        return self.result

    # -- the rest of the character ---------------------------------------------------------
    def _solved(self) -> SolveResult:
        if self.result is None:
            raise InputError("nothing solved yet: call session.solve() first")
        return self.result

    def expressions(self, names: Sequence[str] | None = None, *, transfer: str | None = None) -> Iterator[SynthesizedExpression]:
        """Stream the last solve's expressions (and inbetweens), as ``Synthesizer.expressions``.
        ``transfer``: another transfer than the options' (``PREVIEW_TRANSFER``: a quick solve's
        expressions as ``write`` makes them, blended directly)."""
        r = self._solved()
        options = self.options if transfer is None else replace(self.options, transfer=transfer)
        synth = Synthesizer(self.characters, r.composition, r.sculpt, options, cache=self._cache, threads=self.threads)
        return synth.expressions(self.inputs.expressions(names))

    def write(
        self,
        output: str,
        *,
        overlay: str | None = None,
        report: str | None = None,
        save_recipe: str | None = None,
        strict: bool | None = None,
    ) -> JobReport:
        """Author the last solve as ``blendsynth synth`` does (every file or none); returns the
        report, whose ``solve`` says what was written: ``"exact"`` (after ``solve_exact``: the
        bytes ``synth`` writes) or ``"quick"`` (a warm solve: the file is marked as a preview,
        and its expressions are blended directly, ``--transfer direct``, in a third of the time;
        the exact result's use the job's transfer)."""
        r = self._solved()
        self._composer.residual_of(r.composition)
        options = self.options if r.exact else replace(self.options, transfer=PREVIEW_TRANSFER)
        req = SynthRequest(
            target=self._ref.text,
            training=self.inputs.training_texts,
            output=output,
            options=options,
            job=self.job,
            name=self.name,
            overlay=overlay,
            report=report,
            save_recipe=save_recipe,
            run=replace(self.run, threads=self.threads, strict=self.run.strict if strict is None else strict),
        )
        inputs = replace(self.inputs, target_points=r.sculpt)
        solved = Solved(
            composition=r.composition,
            neutral=r.neutral,
            compose_seconds=r.timings.get("compose", 0.0),
            synthesize_seconds=r.timings.get("neutral", 0.0),
            cache=self._cache,
            exact=r.exact,
        )
        return run_job(inputs, req, solved=solved)
