"""Candidate explanations of a gap and their fits.

A candidate is an effect of the plant's registry (its :class:`~.model.DiagnosisModel`'s ``effects``): one the
sim configuration leaves off, or one it has on, refit (scale 1 = the bench file's size);
a sensor channel's own delay; or the baseline "recalibrate the nominal parameters only".
An effect enters the compiled model where the physics puts it
(its parameter slots in the force, torque and flow balances); the fit searches
its magnitude: the effect's parameter vector is ``scale x`` the magnitudes
configured for it in the bench file (the shape of e.g. a Stribeck curve is kept,
its size is fitted). Feedback-spring offset may take either sign.

Every evaluation is a full replay of the recording through the batched solver
(the plant's :meth:`DiagnosisModel.simulate_into`, candidates in parallel), reduced at
once to per-window sums of squared residuals, so that training loss, held-out
gap and bootstraps come from the same numbers.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from hydraulics_sim.diagnosis.metrics import Scorer, batch_window_sse
from hydraulics_sim.diagnosis.model import DiagnosisModel
from hydraulics_sim.diagnosis.recording import Prepared

RECALIBRATE = "recalibrate_nominal"
RECAL_ROUNDS = 4                         # pattern-search rounds of the recalibration ...
RECAL_POINTS = 6                         # ... and the points across each band in the first
AT_BOUND = 0.03                          # a fitted value within 3 % of its band's (log) width of an end sits on it
# (1 % missed a bulk modulus fitted to a 1.1 GPa rig at 1.364 GPa, 0.3 % off the band's
# 1.36 GPa end, where the other values had moved with it: the note "looks wrong" went unsaid)


def tolerances(raw: dict | None, model: DiagnosisModel, source: str = "<bench>") -> dict[str, tuple[float, float]]:
    """The recalibration's bounds [SI] per nominal parameter: the bench file's ``tolerances``
    section (``name: [low, high]``) or, without one, the plant's ``recalibrated`` factor
    bands around the nominal values. Parameters whose nominal value is 0 are left out (no
    log factor).

    Raises:
        DiagnosisError: an unknown parameter, bounds that are not two finite positive
            numbers, or a band that does not contain the nominal value.
    """
    from hydraulics_sim.diagnosis.recording import DiagnosisError

    section = (raw or {}).get("tolerances")
    if section is None:
        return {n: (model.physics[n] * lo, model.physics[n] * hi) for n, (lo, hi) in model.recalibrated.items()
                if model.physics.get(n, 0.0) > 0.0}
    if not isinstance(section, dict):
        raise DiagnosisError(f"{source}: tolerances must map parameter names to [low, high], not {section!r}")
    out = {}
    for name, band in section.items():
        if name not in model.physics or name not in model.parameter_index:
            raise DiagnosisError(f"{source}: tolerances: {name!r} is not a parameter of the bench file")
        try:
            lo, hi = (float(x) for x in band)
        except (TypeError, ValueError):
            raise DiagnosisError(f"{source}: tolerances: {name} must be [low, high] in SI units, not {band!r}") from None
        nominal = model.physics[name]
        if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 < lo <= nominal <= hi):
            raise DiagnosisError(f"{source}: tolerances: {name} = [{lo:g}, {hi:g}] must be positive and contain "
                                 f"the nominal value {nominal:g}")
        out[name] = (lo, hi)
    return out
SCALES = np.geomspace(0.03, 30.0, 10)  # first grid of magnitudes (x configured value)
ZOOM_ROUNDS = 3                         # refinements around the best magnitude
ZOOM_TOP = 5                            # candidates that get the dense second grid
ZOOM_DEEP = 3                           # candidates zoomed further ...
ZOOM_BASINS = 2                         # ... around this many distinct local minima
BATCH = 16                              # parameter sets per solver call (memory: 16 x T x 28 doubles)


@dataclass(eq=False)  # hashed by identity: used as a key of fixed settings
class Candidate:
    name: str
    reference: dict[str, float]       # parameter -> value at scale 1 (SI)
    enters: str
    signed: bool = False
    refit: bool = False               # on in the sim already: scale 1 is the bench file's size
    neutral: dict[str, float] = field(default_factory=dict)   # parameter -> its value with the effect off
    index: dict[str, int] = field(default_factory=dict)       # parameter -> its slot in the parameter vector
    effect: type | None = None        # the registry's class (its shapes), None: a size only
    shape: dict[str, float] = field(default_factory=dict)     # shape parameter -> value (effect.shapes)
    fixed: dict[str, float] = field(default_factory=dict)     # shape slots -> value, not scaled
    unshaped: dict[str, float] = field(default_factory=dict)  # the bench file's reference (the shape's origin)
    slots: dict[str, float] = field(default_factory=dict)     # the shape slots as the sim has them

    def apply(self, p: np.ndarray, scale: float) -> None:
        for key, value in self.reference.items():
            p[self.index[key]] = self.neutral[key] + scale * (value - self.neutral[key])
        for key, value in self.fixed.items():
            p[self.index[key]] = value

    def values(self, scale: float) -> dict[str, float]:
        return {**{k: self.neutral[k] + scale * (v - self.neutral[k]) for k, v in self.reference.items()},
                **self.fixed}

    @property
    def shapes(self) -> dict:
        """The effect's shape parameters (:class:`hydraulics_sim.effect.Shape`), none for a delay."""
        return dict(getattr(self.effect, "shapes", {}) or {})

    def with_shape(self, shape: dict[str, float]) -> Candidate:
        """This candidate with the effect's ``shape`` (its size reference kept)."""
        reference, fixed = self.effect.shaped(self.unshaped, shape, self.slots)
        return replace(self, reference=reference, fixed=fixed, shape=dict(shape))


def effect_candidates(model: DiagnosisModel, names: list[str] | None = None) -> tuple[list[Candidate], list[str]]:
    """Every model effect of the registry (or those in ``names``), each with its configured
    magnitudes as the reference (scale 1). An effect the sim has on already is refit: the
    rig may show it at another size than the bench file says (scale 0 would be none of it,
    1 the bench file's), so it is a candidate like the others, not taken as exact.
    Returns (candidates, notes on the ones left out or refit)."""
    out, notes = [], []
    for name in names or []:
        if name not in model.effects:
            notes.append(f"{name}: not a model effect of the {model.plant} plant (a sensor effect's time offset "
                         f"is estimated by the alignment, noise is the floor the gap is measured above)")
    for name, cls in model.effects.items():
        if names is not None and name not in names:
            continue
        refit = name in model.enabled
        configured = model.effect_settings.get(name, {})
        # (refit: scale 1 must be the sim's values exactly, unconfigured keys neutral as there)
        reference = model.effect_values(name) if refit else {k: configured.get(k, 0.0) for k in cls.parameters}
        if all(reference[k] == cls.parameters[k] for k in reference):
            notes.append(f"{name}: no magnitude configured in the bench file's effects section; cannot fit its scale")
            continue
        if refit:
            notes.append(f"{name}: on in the sim configuration; its size is refit like any candidate's "
                         f"(scale 1 = the bench file's)")
        slot_names = tuple(getattr(cls, "shape_slots", ()))
        base = model.parameter_vector()
        slots = {k: float(base[model.parameter_index[k]]) for k in slot_names}
        c = Candidate(name, reference, cls.enters + (" (on in the sim: its size refit)" if refit else ""),
                      signed=name in model.signed_effects, refit=refit, neutral=dict(cls.parameters),
                      index={k: model.parameter_index[k] for k in (*reference, *slot_names)}, effect=cls,
                      unshaped=dict(reference), slots=slots)
        if c.shapes:
            c.shape = dict(cls.shape_of(reference, slots))
        out.append(c)
    return out, notes


DELAY = "sensor_delay"                 # a channel's own delay: candidate "sensor_delay:<signal>"
DELAY_GRID = np.arange(0.0, 20.25, 0.25)     # delays tried [samples] (0-20 ms at 1 kHz; a delay is not a lead)


@dataclass(eq=False)
class DelayCandidate(Candidate):
    """One sensor channel's own delay (a transducer filter, a gateway, a bus): the recorded
    channel is the plant's value ``delay`` earlier. Its "scale" is the delay in samples;
    it acts on the replay's outputs, not on the model's parameters."""

    column: int = 0                   # the channel's column in the prepared signals
    dt: float = 1e-3

    def apply(self, p: np.ndarray, scale: float) -> None:
        pass   # (no model parameter: see :func:`delayed`)

    def values(self, scale: float) -> dict[str, float]:
        return {"delay_s": float(scale) * self.dt}


def delay_candidates(signals: tuple[str, ...], clear: list[str], dt: float) -> list[DelayCandidate]:
    """A delay candidate for each channel in ``clear`` (the channels whose own lag the
    WHERE stage found clear: :func:`hydraulics_sim.diagnosis.metrics.channel_lags`)."""
    return [DelayCandidate(f"{DELAY}:{name}", {"delay_s": dt}, f"the {name} channel's timing: a sensor or "
                           f"transport delay of that channel alone", column=signals.index(name), dt=dt)
            for name in clear]


def delayed(sim: np.ndarray, column: int, samples: float) -> np.ndarray:
    """``sim`` (T, n_signals) with one column delayed by ``samples`` (fractional: linear
    interpolation; held at the ends)."""
    out = sim.copy()
    index = np.arange(sim.shape[0], dtype=float)
    out[:, column] = np.interp(index - samples, index, sim[:, column])
    return out


def fit_delays(scorer: Scorer, nominal: np.ndarray, candidates: list[DelayCandidate]) -> dict[str, Fit]:
    """Each channel delay fitted on the training windows over DELAY_GRID, on the nominal
    replay ``nominal`` (T-1, n_signals; no solver run: a delay moves outputs only)."""
    fits = {}
    for c in candidates:
        evaluations = [Evaluation(c.name, {c.name: float(d)}, scorer.window_sse(delayed(nominal, c.column, d)))
                       for d in DELAY_GRID]
        best = min(evaluations, key=lambda e: scorer.train_loss(e.sse))
        fits[c.name] = Fit(c.name, evaluations, best, c.values(best.settings[c.name]))
    return fits


@dataclass
class Evaluation:
    label: str
    settings: dict[str, float]        # candidate -> scale (recalibration: parameter -> factor)
    sse: np.ndarray                   # (n_windows, n_signals); NaN outside the fit windows of a partial run
    params: np.ndarray | None = None  # the parameter vector of a partial run (:meth:`Evaluator.complete`)

    @property
    def partial(self) -> bool:
        return self.params is not None


@dataclass
class Evaluator:
    """Runs parameter sets through the replay and keeps every evaluation.

    A search compares its trials by the training loss alone, and the training windows end at
    the fit horizon (:func:`.metrics.split`): ``partial=True`` replays only up to there (their
    last sample and the one after it, for the one-sample tolerance), the windows beyond are
    NaN, and :meth:`complete` replays a search's result over the whole recording before its
    held-out gap is read (:meth:`.metrics.Scorer.gaps` refuses a NaN). On a 60 s recording
    with the default 24 s horizon a search run costs a third of a whole replay."""

    prepared: Prepared
    scorer: Scorer
    base: np.ndarray                  # nominal parameter vector of the sim configuration
    model: DiagnosisModel
    progress: Callable[[int], None] = lambda n: None
    evaluations: list[Evaluation] = field(default_factory=list)
    failed: int = 0                   # runs whose outputs were not finite (scored as infinitely bad)

    def __post_init__(self) -> None:
        self.columns = self.model.output_columns()[self.prepared.columns]
        self.limits = self.model.sensor_ranges()[self.prepared.columns]   # transducer range

    def _rows(self, partial: bool) -> int:
        """Sim rows a replay needs: all, or (partial) up to the sample after the last training one."""
        total = self.prepared.inputs.shape[0]
        if not partial:
            return total
        sc = self.scorer
        return min(total, sc.sim_slice.start + sc.fit_rows)

    def _replay(self, params: np.ndarray, y0: np.ndarray, partial: bool = False) -> np.ndarray:
        """(B, T, out_width) outputs (T: :meth:`_rows`) into one reused buffer (no per-run temporaries)."""
        n, rows = params.shape[0], self._rows(partial)
        size = n * rows * self.model.out_width
        if getattr(self, "_buffer", None) is None or self._buffer.size < size:
            self._buffer = np.empty(max(n, BATCH) * self.prepared.inputs.shape[0] * self.model.out_width)
        out = self._buffer[:size].reshape(n, rows, self.model.out_width)
        y0 = np.ascontiguousarray(np.broadcast_to(y0, (n, self.prepared.y0.size)), dtype=float)
        self.model.simulate_into(y0, np.ascontiguousarray(self.prepared.inputs[:rows]),
                                 np.ascontiguousarray(params, dtype=float), self.prepared.dt, out)
        return out

    def simulate(self, params: np.ndarray, y0: np.ndarray | None = None, partial: bool = False) -> np.ndarray:
        """Measured-signal outputs (B, T, n_signals) of parameter sets ``params``, from
        the recording's initial state or from ``y0`` ((n,) or (B, n)); ``partial``: up to
        the fit horizon only (:meth:`_rows`)."""
        out = self._replay(params, self.prepared.y0 if y0 is None else y0, partial)
        # what the rig's transducers would read: saturated at their range
        return np.clip(out[:, :, self.columns], self.limits[:, 0], self.limits[:, 1])

    def window_sse(self, params: np.ndarray, partial: bool = False) -> np.ndarray:
        """(B, n_windows, n_signals) of parameter sets ``params``, reduced by a compiled kernel;
        ``partial``: the training windows only, the others NaN."""
        out = self._replay(params, self.prepared.y0, partial)
        sc = self.scorer
        n = sc.fit_rows if partial else sc.rig.shape[0]
        sse = batch_window_sse(out, self.columns, np.ascontiguousarray(self.limits[:, 0]),
                               np.ascontiguousarray(self.limits[:, 1]), sc.sim_slice.start, sc.rig[:n], sc.scale,
                               sc.split.window[:n], sc.split.n_windows)
        if partial:
            sse[:, sc.beyond_fit, :] = np.nan
        return sse

    def run(self, labelled: list[tuple[str, dict[str, float], np.ndarray]], partial: bool = False) -> list[Evaluation]:
        """Evaluate (label, settings, parameter vector) triples in batches (``partial``: up
        to the fit horizon; :meth:`complete` the one whose held-out gap is wanted)."""
        done = []
        train = self.scorer.split.train
        for start in range(0, len(labelled), BATCH):
            chunk = labelled[start:start + BATCH]
            for (label, settings, p), sse in zip(chunk, self.window_sse(np.array([c[2] for c in chunk]), partial)):
                sse = self._finite_or_failed(sse, train if partial else slice(None))
                done.append(Evaluation(label, settings, sse, p.copy() if partial else None))
            self.progress(len(chunk))
        self.evaluations.extend(done)
        return done

    def complete(self, evaluation: Evaluation) -> Evaluation:
        """``evaluation`` over the whole recording (a partial one replayed again; a whole one as it is)."""
        if not evaluation.partial:
            return evaluation
        sse = self._finite_or_failed(self.window_sse(evaluation.params[None, :])[0], slice(None))
        self.progress(1)
        return Evaluation(evaluation.label, evaluation.settings, sse)

    def _finite_or_failed(self, sse: np.ndarray, windows) -> np.ndarray:
        """``sse``, or all inf (and counted in :attr:`failed`) for a run that left the model's
        valid range: a non-finite sum in ``windows``."""
        if np.all(np.isfinite(sse[windows])):
            return sse
        self.failed += 1
        return np.full_like(sse, np.inf)

    def params(self, settings: dict[Candidate, float]) -> np.ndarray:
        p = self.base.copy()
        for candidate, scale in settings.items():
            candidate.apply(p, scale)
        return p


@dataclass
class Fit:
    """The best training fit of one candidate (or combination) and its evaluations."""

    name: str
    evaluations: list[Evaluation]
    best: Evaluation
    parameters: dict[str, float]      # fitted values, SI
    uncertainty: dict[str, tuple[float, float]] = field(default_factory=dict)  # 5-95 % bootstrap range
    at_bound: dict[str, str] = field(default_factory=dict)   # recalibration: parameter -> "low"/"high" end


def _grid(candidate: Candidate) -> np.ndarray:
    return np.concatenate([-SCALES[::-2][::-1], SCALES]) if candidate.signed else SCALES


def fit_effects(evaluator: Evaluator, candidates: list[Candidate], fixed: dict[Candidate, float] | None = None,
                label_prefix: str = "", grids: dict[str, np.ndarray] | None = None) -> dict[str, Fit]:
    """Fit each candidate's scale on the training windows (others ``fixed``): a log grid
    for all candidates in one batched run, then a finer grid between the best point's
    neighbours, then the parabola through the best three (in log scale)."""
    fixed = dict(fixed or {})
    score = evaluator.scorer.train_loss
    grids = grids or {c.name: _grid(c) for c in candidates}
    first = []
    for c in candidates:
        for s in grids[c.name]:
            first.append((label_prefix + c.name, {c.name: float(s)}, evaluator.params({**fixed, c: float(s)})))
    by_name: dict[str, list[Evaluation]] = {c.name: [] for c in candidates}
    for e in evaluator.run(first, partial=True):
        by_name[next(iter(e.settings))].append(e)
    # zoom in. The loss over a magnitude is rugged where an event (a stop contact, a
    # lightly damped chamber) comes or goes with the magnitude: minima of almost equal
    # training loss sit 30 % apart with higher ground between. So: a dense second grid
    # for the most promising candidates, then zooms around the two best local minima.
    def ranked():
        return sorted(candidates, key=lambda c: min(score(e.sse) for e in by_name[c.name]))

    after_grid = ranked()   # the dense grid and the sparse one split the candidates as the first grid ranked them
    schedule = [(after_grid[:ZOOM_TOP], 11, 1), (after_grid[ZOOM_TOP:], 3, 1)]
    for round_ in range(2 + ZOOM_ROUNDS - 1):
        active, n_points, basins = schedule[round_] if round_ < 2 else (ranked()[:ZOOM_DEEP], 4, ZOOM_BASINS)
        batch = []
        for c in active:
            for x in _zoom_points([e.settings[c.name] for e in by_name[c.name]],
                                  [score(e.sse) for e in by_name[c.name]], n_points, basins):
                batch.append((label_prefix + c.name, {c.name: float(x)}, evaluator.params({**fixed, c: float(x)})))
        for e in evaluator.run(batch, partial=True):
            by_name[next(iter(e.settings))].append(e)
    active = ranked()[:ZOOM_DEEP]
    third = []
    for c in active:
        s_best = _parabola([e.settings[c.name] for e in by_name[c.name]], [score(e.sse) for e in by_name[c.name]])
        if s_best is not None and not np.any(np.isclose(s_best, [e.settings[c.name] for e in by_name[c.name]], rtol=1e-4)):
            third.append((label_prefix + c.name, {c.name: s_best}, evaluator.params({**fixed, c: s_best})))
    for e in evaluator.run(third, partial=True):
        by_name[next(iter(e.settings))].append(e)
    fits = {}
    for c in candidates:
        best = evaluator.complete(min(by_name[c.name], key=lambda e: score(e.sse)))
        fits[c.name] = Fit(label_prefix + c.name, by_name[c.name], best, c.values(best.settings[c.name]))
    return fits


def expected_runs(grid_sizes: list[int]) -> int:
    """About how many replays :func:`fit_effects` makes (for the progress bar)."""
    n = len(grid_sizes)
    return (sum(grid_sizes) + 11 * min(n, ZOOM_TOP) + 3 * max(0, n - ZOOM_TOP)
            + 4 * ZOOM_BASINS * min(n, ZOOM_DEEP) * (ZOOM_ROUNDS - 1) + min(n, ZOOM_DEEP))


def _zoom_points(scales: list[float], losses: list[float], n_points: int, basins: int) -> list[float]:
    """New magnitudes between the neighbours of the ``basins`` best local minima."""
    order = np.argsort(scales)
    x, y = np.asarray(scales)[order], np.asarray(losses)[order]
    minima = [i for i in range(x.size) if (i == 0 or y[i] <= y[i - 1]) and (i == x.size - 1 or y[i] <= y[i + 1])]
    chosen: list[int] = []
    for i in sorted(minima, key=lambda i: y[i]):   # distinct basins: at least 10 % apart
        if len(chosen) < basins and all(abs(x[i] - x[j]) > 0.1 * max(abs(x[i]), abs(x[j])) for j in chosen):
            chosen.append(i)
    minima = chosen
    out = []
    for i in minima:
        lo, hi = x[max(i - 1, 0)], x[min(i + 1, x.size - 1)]
        fine = np.geomspace(lo, hi, n_points + 2)[1:-1] if lo * hi > 0 else np.linspace(lo, hi, n_points + 2)[1:-1]
        out += [v for v in fine if not np.any(np.isclose(v, x, rtol=1e-4)) and not np.any(np.isclose(v, out, rtol=1e-4))]
    return out


def _parabola(scales: list[float], losses: list[float]) -> float | None:
    """Minimum of the parabola through the best point and its two neighbours (log scale
    when they share a sign), or None."""
    order = np.argsort(scales)
    s, l = np.asarray(scales)[order], np.asarray(losses)[order]
    i = int(np.argmin(l))
    if i == 0 or i == s.size - 1:
        return None
    if not np.all(np.isfinite(l[i - 1:i + 2])):
        return None
    x = np.log(np.abs(s[i - 1:i + 2])) if np.all(s[i - 1:i + 2] > 0) or np.all(s[i - 1:i + 2] < 0) else s[i - 1:i + 2]
    y = l[i - 1:i + 2]
    denom = (x[0] - x[1]) * (x[0] - x[2]) * (x[1] - x[2])
    if denom == 0 or not np.isfinite(denom):
        return None
    a = (x[2] * (y[1] - y[0]) + x[1] * (y[0] - y[2]) + x[0] * (y[2] - y[1])) / denom
    b = (x[2] ** 2 * (y[0] - y[1]) + x[1] ** 2 * (y[2] - y[0]) + x[0] ** 2 * (y[1] - y[2])) / denom
    if a <= 0:
        return None
    xm = float(np.clip(-b / (2 * a), x[0], x[2]))
    if np.all(s[i - 1:i + 2] > 0):
        return float(np.exp(xm))
    if np.all(s[i - 1:i + 2] < 0):
        return -float(np.exp(xm))
    return xm


def fit_recalibration(evaluator: Evaluator, model: DiagnosisModel, bounds: dict[str, tuple[float, float]] | None = None,
                      iterations: int = 4, step: float = 0.05, start: dict[str, float] | None = None,
                      effect: Candidate | None = None, wide: bool | None = None, shape: bool = False,
                      pattern: bool = True, also: Candidate | None = None) -> Fit:
    """Baseline: the nominal parameters within ``bounds`` (:func:`tolerances`) fitted on
    the training windows, in log factors; no effect term is added. First a coordinate
    pattern search over each band (:data:`RECAL_ROUNDS` rounds, all points of a round in
    one batched run, the band's ends included in the first): the loss over a nominal
    value is far from quadratic (an event such as the relief opening or a stroke's end
    comes earlier or later), and Gauss-Newton steps from the nominal point were a few
    per cent where the rig was 30 % off (bulk modulus 1.1 GPa against 1.6: LM stopped at
    1.55). Then Levenberg-Marquardt polishes (finite-difference Jacobian; a step is
    clipped into the bands). ``Fit.at_bound``: the parameters whose fitted value sits
    on an end of its band.

    ``start``: factors [x nominal] to start from (an earlier fit's ``best.settings``);
    the search then skips the first, band-wide round unless ``wide``. ``effect``: fit that candidate's
    scale jointly, as one more coordinate (log of its magnitude within SCALES' range, its
    sign kept from ``start[effect.name]``, which must then be given); with ``shape``, the
    effect's shape parameters too (each within its physical bounds, from ``effect.shape``;
    in ``best.settings`` as ``<effect>:<shape>``; one on a bound is in ``at_bound``).
    ``also``: a second effect whose scale is fitted jointly as well (an effect pair with
    the nominal values; its start and sign from ``start[also.name]``, its shape its own,
    not fitted). ``pattern=False``: the LM polish alone, from ``start``."""
    bounds = tolerances(None, model) if bounds is None else bounds
    names = [n for n in bounds if model.physics.get(n, 0.0) > 0.0 and bounds[n][1] > bounds[n][0]]
    lower = [np.log(bounds[n][0] / model.physics[n]) for n in names]
    upper = [np.log(bounds[n][1] / model.physics[n]) for n in names]
    if also is not None and effect is None:
        raise ValueError("fit_recalibration: also= needs effect=")
    sized = [c for c in (effect, also) if c is not None]   # the effects whose scales are coordinates
    signs = [float(np.sign(start[c.name]) or 1.0) for c in sized]
    for _c in sized:
        lower.append(np.log(SCALES[0]))
        upper.append(np.log(SCALES[-1]))
    n_sized = len(sized)
    shape_names = list(effect.shapes) if effect is not None and shape else []
    for key in shape_names:
        sh = effect.shapes[key]
        lower.append(np.log(sh.low) if sh.log else sh.low)
        upper.append(np.log(sh.high) if sh.log else sh.high)
    lower, upper = np.array(lower), np.array(upper)
    n_nominal = len(names)
    scorer = evaluator.scorer
    train_mask = np.isin(scorer.split.window, scorer.split.train)
    idx = np.flatnonzero(train_mask)[::4]

    def shape_at(theta: np.ndarray) -> dict[str, float]:
        return {key: float(np.exp(t) if effect.shapes[key].log else t)
                for key, t in zip(shape_names, theta[n_nominal + n_sized:])}

    def settings_of(theta: np.ndarray) -> dict[str, float]:
        out = dict(zip(names, np.exp(theta[:n_nominal])))
        for k, (c, sign) in enumerate(zip(sized, signs)):
            out[c.name] = sign * float(np.exp(theta[n_nominal + k]))
        if effect is not None:
            out.update({f"{effect.name}:{k}": v for k, v in shape_at(theta).items()})
        return out

    def params_for(theta: np.ndarray) -> np.ndarray:
        p = evaluator.base.copy()
        for name, t in zip(names, theta):
            p[model.parameter_index[name]] = model.physics[name] * np.exp(t)
        if effect is not None:
            shaped = effect.with_shape(shape_at(theta)) if shape_names else effect
            shaped.apply(p, signs[0] * np.exp(theta[n_nominal]))
        if also is not None:
            also.apply(p, signs[1] * np.exp(theta[n_nominal + 1]))
        return p

    # the LM's residuals are weighted so that their squares sum, window by window, to the
    # capped training loss the search minimises (metrics.WINDOW_CAP): an event the replay
    # places tens of ms off in one window must not steer the step (set at each iteration)
    weight = np.ones((idx.size, scorer.rig.shape[1]))
    train_windows = np.unique(scorer.split.window[idx])
    position = np.searchsorted(train_windows, scorer.split.window[idx])

    def residual(sim: np.ndarray) -> np.ndarray:
        return (weight * (scorer.rig[idx] - sim[scorer.sim_slice][idx]) / scorer.scale).ravel()

    evals: list[Evaluation] = []

    def evaluate(thetas: list[np.ndarray]) -> list[Evaluation]:
        # (the compiled per-window kernel: the same sums as scorer.window_sse of the
        # saturated outputs, without the (B, T, S) temporaries)
        ps = np.array([params_for(t) for t in thetas])
        sse = evaluator.window_sse(ps, partial=True)
        evaluator.progress(len(thetas))
        done = [Evaluation(RECALIBRATE, settings_of(t), s, q) for t, s, q in zip(thetas, sse, ps)]
        evals.extend(done)
        return done

    theta = np.zeros(lower.size)
    if start is not None:
        first = [np.log(start.get(n, 1.0)) for n in names]
        first += [np.log(max(abs(start[c.name]), SCALES[0])) for c in sized]
        first += [np.log(effect.shape[k]) if effect.shapes[k].log else effect.shape[k] for k in shape_names]
        theta = np.clip(np.array(first), lower, upper)
    current = evaluate([theta])[0]
    width = upper - lower
    wide = start is None if wide is None else wide
    for round_ in range(0 if wide else 1, RECAL_ROUNDS if pattern else 0):
        trials = []
        for j in range(theta.size):
            if round_ == 0:
                points = np.linspace(lower[j], upper[j], RECAL_POINTS)
            else:
                h = width[j] / 2.0 ** (round_ + 1)
                points = np.clip(theta[j] + np.array([-h, -h / 2, h / 2, h]), lower[j], upper[j])
            for x in points:
                if abs(x - theta[j]) > 1e-9 * max(width[j], 1e-12):
                    t = theta.copy()
                    t[j] = x
                    trials.append((j, t))
        if not trials:
            break
        done = evaluate([t for _, t in trials])
        loss = np.array([scorer.train_loss(e.sse) for e in done])
        best_per = {}
        for (j, t), value, e in zip(trials, loss, done):
            if value < scorer.train_loss(current.sse) and (j not in best_per or value < best_per[j][0]):
                best_per[j] = (value, t[j], e)
        if not best_per:
            continue
        combined = theta.copy()
        for j, (_, x, _) in best_per.items():
            combined[j] = x
        options = [(v, e, np.where(np.arange(theta.size) == j, x, theta)) for j, (v, x, e) in best_per.items()]
        if len(best_per) > 1:
            e = evaluate([combined])[0]
            options.append((scorer.train_loss(e.sse), e, combined))
        value, e, t = min(options, key=lambda o: o[0])
        current, theta = e, t
    lam = 1e-2
    for _ in range(iterations):
        # (a difference step away from the band's upper end, so that every run stays inside it)
        weight = scorer.window_weights(current.sse, train_windows)[position]
        thetas = [theta] + [theta + (step if theta[j] + step <= upper[j] else -step) * np.eye(theta.size)[j]
                            for j in range(theta.size)]
        sims = evaluator.simulate(np.array([params_for(t) for t in thetas]), partial=True)
        evaluator.progress(len(thetas))
        r0 = residual(sims[0])
        jac = np.column_stack([(residual(s) - r0) / (t - theta)[j] for j, (s, t) in enumerate(zip(sims[1:], thetas[1:]))])
        if not (np.all(np.isfinite(jac)) and np.all(np.isfinite(r0))):
            break   # a run that did not stay finite: the fit so far stands (a NaN step would be refused)
        jtj, jtr = jac.T @ jac, jac.T @ r0
        # a value on an end of its band that the loss would push further out stays there (the
        # step is solved for the others: a clipped joint step moved them as if it had gone on,
        # and a bulk modulus fitted to a 1.1 GPa rig crept 0.3 % off the band's 1.36 GPa end)
        tiny = 1e-9 * np.maximum(width, 1e-12)
        free = ~(((theta <= lower + tiny) & (jtr > 0.0)) | ((theta >= upper - tiny) & (jtr < 0.0)))
        trials = []
        for factor in (lam, lam * 10, lam * 100):
            delta = np.zeros_like(theta)
            sub = jtj[np.ix_(free, free)]
            delta[free] = -np.linalg.solve(sub + factor * np.diag(np.diag(sub) + 1e-12), jtr[free])
            trials.append((factor, np.clip(theta + delta, lower, upper)))
        candidates = evaluate([t for _, t in trials])
        k = int(np.argmin([scorer.train_loss(e.sse) for e in candidates]))
        if scorer.train_loss(candidates[k].sse) < scorer.train_loss(current.sse):
            current, theta, lam = candidates[k], trials[k][1], trials[k][0] / 3
        else:
            lam *= 100
    evaluator.evaluations.extend(evals)
    current = evaluator.complete(current)
    parameters = {n: model.physics[n] * current.settings[n] for n in names}
    # (the nominal factors' and the shapes' coordinates: the effect's size has no bound to report)
    keep = [*range(n_nominal), *range(n_nominal + n_sized, n_nominal + n_sized + len(shape_names))]
    labels = [*names, *(f"{effect.name}:{k}" for k in shape_names)]
    fitted, lower, upper = theta[keep], lower[keep], upper[keep]
    width = np.maximum(width[keep], 1e-12)
    at_bound = {n: ("low" if fitted[j] - lower[j] <= AT_BOUND * width[j] else "high")
                for j, n in enumerate(labels)
                if upper[j] > lower[j] and min(fitted[j] - lower[j], upper[j] - fitted[j]) <= AT_BOUND * width[j]}
    return Fit(RECALIBRATE, evals, current, parameters, at_bound=at_bound)


SHAPE_LOCAL = (0.7, 0.85, 1.18, 1.4)     # sizes around a shaped fit, its bootstrap's evaluations


def fit_shape(evaluator: Evaluator, model: DiagnosisModel, candidate: Candidate, fit: Fit) -> tuple[Candidate, Fit]:
    """The size and shape of ``candidate`` fitted together on the training windows, from
    its size fit ``fit`` and its configured shape: the pattern search and LM of
    :func:`fit_recalibration` over (log size, shape parameters within their physical
    bounds), no nominal value moved. Returns the shaped candidate and its fit (with
    evaluations at sizes around the fitted one, for the bootstrap), or the two given
    when no shape does better."""
    score = evaluator.scorer.train_loss
    s = fit.best.settings[candidate.name]
    searched = fit_recalibration(evaluator, model, {}, iterations=2, start={candidate.name: s}, effect=candidate,
                                 wide=False, shape=True)
    if not score(searched.best.sse) < score(fit.best.sse):
        return candidate, fit
    settings = searched.best.settings
    shaped = candidate.with_shape({k: settings[f"{candidate.name}:{k}"] for k in candidate.shapes})
    scale = settings[candidate.name]
    own = Evaluation(candidate.name, {candidate.name: scale}, searched.best.sse)
    local = evaluator.run([(candidate.name, {candidate.name: scale * f}, evaluator.params({shaped: scale * f}))
                           for f in SHAPE_LOCAL], partial=True)
    best = evaluator.complete(min([own, *local], key=lambda e: score(e.sse)))
    return shaped, Fit(candidate.name, [own, *local], best, shaped.values(best.settings[candidate.name]),
                       at_bound=dict(searched.at_bound))


def shape_runs(n_shapes: int) -> int:
    """About how many replays :func:`fit_shape` makes."""
    return recalibration_runs(n_shapes + 1, iterations=2, wide=False) + len(SHAPE_LOCAL)


def recalibration_runs(n: int, iterations: int = 4, wide: bool = True) -> int:
    """About how many replays :func:`fit_recalibration` of ``n`` coordinates makes (the
    progress bar's share): the pattern search's rounds, their combined points, the LM."""
    search = (n * RECAL_POINTS if wide else 0) + (RECAL_ROUNDS - 1) * 4 * n + RECAL_ROUNDS
    return 1 + search + iterations * (n + 4)


def bootstrap_parameters(fit: Fit, candidate: Candidate, scorer: Scorer, rng: np.random.Generator,
                         n: int = 200) -> dict[str, tuple[float, float]]:
    """5-95 % range of the fitted parameters when the training windows are resampled."""
    scales = np.array([e.settings[candidate.name] for e in fit.evaluations])
    sse = np.array([e.sse for e in fit.evaluations])          # (E, W, S)
    train = scorer.split.train
    picks = []
    per_window = sse[:, train, :].sum(axis=2)                  # (E, n_train)
    for _ in range(n):
        sample = rng.integers(0, train.size, train.size)
        losses = per_window[:, sample].sum(axis=1)
        s = _parabola(list(scales), list(losses))
        picks.append(scales[int(np.argmin(losses))] if s is None else s)
    lo, hi = np.percentile(picks, [5, 95])
    return {k: tuple(sorted((candidate.values(lo)[k], candidate.values(hi)[k]))) for k in candidate.reference}
