"""The diagnosis pipeline as stages, each a function with a typed result: prepare
(:class:`Baseline`: the recording replayed by the nominal sim, aligned, split, its noise),
noise floor, locate (WHERE), gap (:class:`Gap`), fit (:class:`Fits`, WHICH), select
(:class:`Selection`), how far (:class:`HowFar`, HOW FAR); :func:`diagnose` runs them in
order into a :class:`Diagnosis`, the report's data."""
from __future__ import annotations

import sys
import time as _time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from hydraulics_hil.paths import load_yaml
from hydraulics_hil.signals import load_signal_table
from hydraulics_sim.diagnosis import candidates as cand
from hydraulics_sim.diagnosis import metrics, periodic, recording, where
from hydraulics_sim.diagnosis.model import DiagnosisModel, model_for
from hydraulics_sim.diagnosis.recording import DiagnosisError

GAP_SIGNIFICANT = 0.002     # total held-out gap (fraction of range) below which the sim agrees within noise
MIN_REDUCTION = 0.3         # a named explanation removes at least 30 % of the held-out gap ...
MIN_REDUCTION_LOW = 0.15    # ... and at least 15 % in 95 % of the bootstrap resamples (or is top in 90 % of them)
SECOND_GAIN = 0.6           # a second effect must remove 60 % of the gap the first one leaves ...
SECOND_MIN_SCALE = 0.2      # ... at 20 % or more of the bench file's (typical) magnitude of that effect
AMBIGUOUS_MARGIN = 0.05     # two candidates closer than this in reduction, neither clearly on top
PAIR_CANDIDATES = 4
DELAY_CHANNEL_GAIN = 0.3    # stage delays: a clear channel delay named beside the verdict removes 30 % of that channel's gap ...
DELAY_MIN_S = 1.5e-3        # ... and is this long or more (each channel's own latency up to ~1 ms is removed first) ...
DELAY_SHARED = 0.5          # ... and no other channel lags this share of it or more, its residual
DELAY_SHARED_RATIO = 0.9    # ... this much of itself or less when shifted (a dynamic, not a sensor)
SHAPE_TOP = 3               # candidates whose shape is fitted with their size (stage fit)
JOINT_TOP = 3               # effects refit together with the nominal values (stage joint) ...
JOINT_SHAPES = False        # ... and with their shapes in the whole search (off: twice the time, no better)
JOINT_POLISH = 3            # ... else their shapes polished by this many LM steps
# Model selection in stage joint: each named term costs its model this factor on the held-out
# gap (a complexity penalty): recalibration + effect is preferred to the recalibration alone
# (or the effect alone, or the verdict so far) only if its gap x (1 + JOINT_COMPLEXITY) is
# smaller, i.e. it removes a quarter of what the simpler model leaves. (The rule before, 60 %
# of it, refused the right effect on the variant rig where the simpler model's remainder holds
# what no candidate has: drift, another friction curve; flow forces at 0.57 and torque loss at
# 0.59 of the recalibration's gap, the runner-up at 0.97-1.3.)
JOINT_COMPLEXITY = 1.0 / 3.0
# ... except for one effect against the recalibration alone (and against the effect alone, and
# the verdict so far): a term that removes a tenth of what the simpler model leaves. The
# quarter was set against the drive speed ripple, which soaked up coloured noise and drift on
# the no-effect cases (0.85, 0.86 of the recalibration's gap); stage periodic now judges it by
# its line and keeps it out. On the variant rig's 20 cases (seed 1) the other effects' joint
# fits, where no right one was among them, read 0.99 and 1.2 of the recalibration's gap; the
# right ones 0.18-0.53, and 0.80 (a LuGre seal) and 0.89 (flow forces x1.37) where 3/4 refused them
JOINT_EFFECT_COMPLEXITY = 1.0 / 9.0
JOINT_PAIR_STEPS = 3        # stage joint's pairs: LM steps of both effects and the nominal values together ...
JOINT_PAIR_ZOOM = (0.6, 0.8, 1.25, 1.6)   # ... from the second one's size zoomed in around its grid's best
BOOTSTRAP = 300
# the fits train on the training blocks of the recording's first 24 s (the benchmark's
# recordings: all of them), and judge on every held-out block. A search then replays 24 s,
# not the whole recording: the 60 s speed case took 122 s on 2 cores, a search run's replay
# the whole 60 s (issue 25: <= 30 s asked)
FIT_HORIZON_S = 24.0


class Progress:
    """A progress bar on stderr for the solver runs (the long part)."""

    def __init__(self, total: int, label: str = "diagnosis", stream=sys.stderr, enabled: bool = True) -> None:
        self.total, self.done, self.label, self.stream, self.enabled = max(total, 1), 0, label, stream, enabled
        self.start = _time.monotonic()
        self._last = -1.0

    def __call__(self, n: int) -> None:
        self.done += n
        if self.done > self.total:
            self.total = self.done
        now = _time.monotonic()
        if not self.enabled or (now - self._last < 0.5 and self.done < self.total):
            return
        self._last = now
        frac = self.done / self.total
        elapsed = now - self.start
        eta = elapsed / frac - elapsed if frac > 0 else 0.0
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        end = "\n" if self.done >= self.total else "\r"
        print(f"\r{self.label} [{bar}] {100 * frac:3.0f} %  {self.done}/{self.total} replays  "
              f"{elapsed:5.1f} s elapsed, ~{eta:4.0f} s left", end=end, file=self.stream, flush=True)

    def close(self) -> None:
        if self.enabled and self.done < self.total:
            self.total = self.done
            self(0)


@dataclass
class Diagnosis:
    """Everything the diagnosis found; :meth:`summary` is the JSON, :meth:`headline` the short answer."""

    source: str
    config: str
    duration_s: float
    dt: float
    signals: tuple[str, ...]
    unused_signals: tuple[str, ...]
    alignment: metrics.Alignment
    noise: dict[str, float]
    where: dict
    ranking: list[dict]
    outcome: dict
    how_far: dict
    notes: list[str]
    wall_s: float
    split: dict
    traces: dict = field(repr=False, default_factory=dict)   # for the report's plots

    def headline(self) -> str:
        o = self.outcome
        lines = []
        top = self.where["per_signal"][0]
        regime = next((r for r in self.where["regimes"] if r["density"] > 1.0), None)
        band = self.where["bands"][0] if self.where["bands"] else None
        where_text = f"largest gap in {top['signal']} ({top['gap_pct']:.2f} % of range beyond noise)"
        if regime:
            where_text += f", {regime['density']:.1f}x denser when {regime['variable']} is {regime['regime']}"
        if band and band["share"] > 0:
            where_text += f", {100 * band['share']:.0f} % of it in {band['signal']} at " \
                          f"{band['band_hz'][0]:g}-{band['band_hz'][1]:g} Hz"
        lagging = [f"{c['signal']} {c['lag_ms']:+.1f} ms" for c in self.where.get("channel_lags", []) if c["clear"]]
        lines.append(f"WHERE: {where_text}; time offset {1e3 * self.alignment.offset_s:+.1f} ms removed"
                     + (f"; channels off in time on their own (+ lags, - leads): {', '.join(lagging)}"
                        if lagging else ""))
        lines.append(f"WHICH: {o['text']}")
        hf = self.how_far
        lines.append(f"HOW FAR (held-out): total gap {hf['before_pct']:.3f} % -> "
                     f"{hf['after_pct']:.3f} % of range ({hf['shrink_pct']:.0f} % shrink)"
                     if hf.get("after_pct") is not None else
                     f"HOW FAR (held-out): total gap {hf['before_pct']:.3f} % of range; nothing added")
        return "\n".join(lines)

    def summary(self) -> dict:
        spectrum = {k: v for k, v in self.where.items() if k != "spectrum"}
        return {"recording": self.source, "sim_config": self.config, "duration_s": self.duration_s,
                "sample_period_s": self.dt, "signals": list(self.signals),
                "signals_not_recorded": list(self.unused_signals),
                "alignment": {"lag_samples": self.alignment.lag, "offset_s": self.alignment.offset_s,
                              "from_signal": self.alignment.signal},
                "noise_std": self.noise, "split": self.split, "where": spectrum, "ranking": self.ranking,
                "outcome": self.outcome, "how_far": self.how_far, "notes": self.notes, "wall_s": self.wall_s}

    def write_report(self, out_dir: str | Path) -> Path:
        from hydraulics_sim.diagnosis.report import write_report
        return write_report(self, Path(out_dir))


@dataclass
class Baseline:
    """Stage *prepare*: the recording replayed by the nominal sim, aligned, and the scoring
    set up (split into training and held-out blocks, noise per signal, signal ranges)."""

    model: DiagnosisModel              # the plant as the diagnosis sees it (its bench file's values)
    source: str
    prepared: recording.Prepared
    effects: list                      # candidate effects (hydraulics_sim.diagnosis.candidates.Candidate)
    base: np.ndarray                   # the nominal parameter vector
    evaluator: cand.Evaluator
    nominal: np.ndarray                # nominal replay, all samples
    alignment: metrics.Alignment
    sim_slice: slice
    rig: np.ndarray                    # the aligned recording [samples, signals]
    time_axis: np.ndarray              # its time [s]
    split: metrics.Split
    noise: np.ndarray                  # sensor noise std per signal (SI units)
    scale: np.ndarray                  # signal range per signal (SI units)
    scorer: metrics.Scorer
    tolerances: dict = field(default_factory=dict)   # recalibration bounds [SI] (candidates.tolerances)
    table: object = None                             # the plant's signal table (hydraulics_hil.signals)

    @property
    def units(self) -> dict[str, str]:
        return {sig.name: sig.unit for sig in self.table.signals}

    @property
    def inputs(self) -> np.ndarray:
        return self.prepared.inputs[self.sim_slice]


@dataclass
class Gap:
    """Stage *gap*: the nominal sim's gap, per signal on the held-out blocks and in total
    (fractions of range beyond noise)."""

    nominal_sse: np.ndarray
    held_out: np.ndarray
    total: float
    train_total: float


@dataclass
class Fits:
    """Stage *fit*: every candidate fitted alone on the training blocks, and their ranking
    by the held-out gap (rows as in the summary)."""

    by_name: dict                      # candidate name -> candidates.Fit (recalibration included)
    recalibration: object
    ranking: list[dict]
    delays: list = field(default_factory=list)   # the channel-delay candidates fitted


@dataclass
class Selection:
    """Stage *select*: the verdict, the effects named, and the pairs tried."""

    outcome: dict
    named: list[str]
    pairs: list[dict]
    best_pair: dict | None
    joint: dict | None = None          # stage joint: the effect named with recalibrated nominal values
    delays: list = field(default_factory=list)     # stage delays: (DelayCandidate, samples) named beside it
    before_delays: Selection | None = None         # the selection before stage delays (its replay)
    periodic: dict = field(default_factory=dict)   # stage periodic: effect -> its line (periodic.judge), named
    before_periodic: Selection | None = None       # the selection before stage periodic (its replay)


@dataclass
class HowFar:
    """Stage *how far*: the held-out gap before and after the named effects are added."""

    figures: dict
    after: np.ndarray | None           # the replay with them, aligned (None: nothing added)


def load_recording(path: str | Path | dict, partial: bool, notes: list[str],
                   signals: str = "ep_bench/signals.yaml") -> tuple[dict, str]:
    """Columns and a name of the recording (CSV, bag directory or columns), read with the
    plant's signal table ``signals``."""
    if isinstance(path, dict):
        return path, "<columns>"
    damaged: list = []
    columns = recording.load(path, partial, damaged, signals)
    if damaged:
        notes.append(f"{len(damaged)} damaged messages or unreadable parts of the bag left out (--partial): "
                     + "; ".join(f"{t:.3f} s {why}" for t, _topic, why in damaged[:3]))
    return columns, str(path)


def prepare(columns: dict, source: str, model: DiagnosisModel, candidates: list[str] | None, block_s: float,
            window_s: float, warmup_s: float, time_base: str, notes: list[str],
            tolerances: dict | None = None, table=None, fit_horizon_s: float | None = None) -> Baseline:
    """Stage *prepare*: check and resample the recording, pick the candidates, replay it with
    the nominal sim, check the units, remove the time offset, split, read the noise."""
    prepared = recording.prepare(columns, model, source, min_duration_s=warmup_s + 2 * block_s,
                                 time_base=time_base, notes=notes, table=table)
    effect_list, candidate_notes = cand.effect_candidates(model, candidates)
    notes += candidate_notes
    if not effect_list:
        raise DiagnosisError(f"no candidate effects to try: {notes}")
    base = model.parameter_vector()
    evaluator = cand.Evaluator(prepared, None, base, model)  # scorer set below
    nominal = evaluator.simulate(base[None, :])[0]
    metrics.check_units(prepared, nominal, evaluator.limits)
    if model.offset_from_echo and set(model.inputs) <= set(prepared.echoed):
        alignment = metrics.Alignment(0, 0.0, "the plant side's echo (the sensors' own cycle)", np.zeros((0, 2)))
    else:
        alignment = metrics.align(prepared, nominal, model.alignment_signal)
    sim_slice, rig_slice = alignment.slices(prepared.time.size)
    rig = prepared.measured[rig_slice]
    time_axis = prepared.time[1:][sim_slice]
    sp = metrics.split(time_axis, block_s, window_s, warmup_s, fit_horizon_s)
    left = metrics.split(time_axis, block_s, window_s, warmup_s).train.size - sp.train.size
    if left:
        notes.append(f"fitted on the training blocks of the first {fit_horizon_s:g} s ({sp.train.size} windows of "
                     f"{window_s:g} s; {left} later training windows not used, --fit-horizon to change it); "
                     f"judged on every held-out block ({sp.held_out.size} windows)")
    noise = np.maximum(metrics.noise_std(rig - nominal[sim_slice], prepared.dt), metrics.resolution_noise(rig))
    rig, latencies = metrics.remove_latencies(prepared.signals, rig, nominal[sim_slice], sp.window >= 0,
                                              prepared.dt, noise)
    if latencies:
        notes.append("channel latencies removed (each channel's own sub-sample lag against the sim): "
                     + ", ".join(f"{n} {1e3 * v:+.2f} ms" for n, v in latencies.items()))
    scale = metrics.signal_range(rig, noise)
    scorer = metrics.Scorer(rig=rig, scale=scale, noise=noise, split=sp, sim_slice=sim_slice)
    evaluator.scorer = scorer
    if alignment.lag != 0:
        notes.append(f"the sensors lag the commands by {1e3 * alignment.offset_s:.1f} ms more than the sim "
                     f"(from {alignment.signal}): removed before the analysis (a transport/sensor delay or an "
                     f"offset between the command and sensor clocks)")
    return Baseline(model=model, source=source, prepared=prepared, effects=effect_list, base=base,
                    evaluator=evaluator, nominal=nominal, alignment=alignment, sim_slice=sim_slice, rig=rig,
                    time_axis=time_axis, split=sp, noise=noise, scale=scale, scorer=scorer,
                    tolerances=cand.tolerances(None, model) if tolerances is None else tolerances,
                    table=table or load_signal_table())


def noise_floor(b: Baseline, seed: int) -> None:
    """Stage *noise floor*: what the nominal sim scores against a rig that is the nominal sim
    (replays from initial states drawn within the sensor noise); the scorer reads gaps above it."""
    floor_rng = np.random.default_rng([seed, 1])
    y0_draws = b.prepared.y0 + floor_rng.standard_normal((metrics.FLOOR_DRAWS, b.prepared.y0.size)) * \
        b.model.initial_state_std(b.prepared.signals, b.noise, b.prepared.dt, b.prepared.y0.size)
    replays = b.evaluator.simulate(np.repeat(b.base[None, :], metrics.FLOOR_DRAWS, axis=0), y0=y0_draws)
    b.scorer.set_floor(replays, b.evaluator.limits, b.nominal, floor_rng)


def locate(b: Baseline) -> dict:
    """Stage *locate* (WHERE): the gap by signal, operating regime, frequency band and time window."""
    loc = where.locate(b.prepared.signals, b.rig, b.nominal[b.sim_slice], b.inputs, b.scale, b.noise,
                       b.prepared.dt, b.split.window >= 0, b.model.regimes, b.model.inputs, b.units,
                       pressure_signal=b.model.pressure_signal)
    for w in loc["windows"]:
        w["start_s"] = float(b.time_axis[w["start_index"]])
        w["end_s"] = w["start_s"] + 0.5
    lags = metrics.channel_lags(b.prepared.signals, b.rig, b.nominal[b.sim_slice], b.prepared.dt,
                                b.split.window >= 0)
    loc["channel_lags"] = [{"signal": c.signal, "lag_ms": 1e3 * c.lag_s, "residual_ratio": c.residual_ratio,
                            "clear": c.clear} for c in lags]
    return loc


def channel_lag_notes(channel_lags: list[dict]) -> list[str]:
    """One note per channel whose own lag is clear (:func:`.metrics.channel_lags`)."""
    edge = 1e3 * metrics.CHANNEL_LAG_MAX_S
    out = []
    for c in channel_lags:
        if not c["clear"]:
            continue
        at_edge = f" (at the +-{edge:g} ms end of the search: more, or not a shift at all)" \
            if abs(c["lag_ms"]) >= edge - 0.5 else ""
        shifted = f"its residual {100 * (1 - c['residual_ratio']):.0f} % smaller shifted"
        if c["lag_ms"] > 0:
            out.append(f"{c['signal']} lags the sim by {c['lag_ms']:.1f} ms beyond the common offset{at_edge} "
                       f"({shifted}): a sensor or transport delay on that channel, or a dynamic slower than "
                       f"modelled there (e.g. entrained air); not removed")
        else:
            out.append(f"{c['signal']} leads the sim by {-c['lag_ms']:.1f} ms beyond the common offset{at_edge} "
                       f"({shifted}): no sensor delay does that; a dynamic faster than modelled there (e.g. a "
                       f"time constant in the bench file too long)")
    return out


def delay_channels(channel_lags: list[dict]) -> list[str]:
    """The channels that get a ``sensor_delay`` candidate: a clear lag (the recorded channel
    behind the sim; a lead is no delay) inside the search's range (one at its end is no
    measured delay: a drive 10x faster than the bench file's showed as -20.0 ms)."""
    edge = 1e3 * metrics.CHANNEL_LAG_MAX_S
    return [c["signal"] for c in channel_lags if c["clear"] and 0.0 < c["lag_ms"] < edge - 0.5]


def nominal_gap(b: Baseline, notes: list[str]) -> Gap:
    """Stage *gap*: the nominal sim's gap on the held-out and training blocks."""
    sse = cand.Evaluation("nominal", {}, b.scorer.window_sse(b.nominal)).sse
    held = b.scorer.gaps(sse, b.split.held_out)
    total = float(b.scorer.total(held))
    train = float(b.scorer.total(b.scorer.gaps(sse, b.split.train)))
    if train < 0.25 * total:
        notes.append(f"the training blocks show little of the gap the held-out blocks show ({100 * train:.2f} % "
                     f"vs {100 * total:.2f} % of range): their excitation may miss what differs, so the fitted "
                     f"magnitudes are poorly determined (see their 5-95 % ranges); record training blocks that work "
                     f"the same parts of the bench (e.g. the cylinder) in another way")
    return Gap(nominal_sse=sse, held_out=held, total=total, train_total=train)


def periodic_lines(b: Baseline, notes: list[str]) -> dict:
    """Stage *periodic* (WHICH, first part): each of the plant's periodic effects
    (:attr:`DiagnosisModel.periodic`, a line at a fixed order of a shaft's rotation) judged
    in the frequency domain (:func:`.periodic.judge`), where the phase of the sim's line,
    drifting against the rig's, does not matter. An effect whose line is absent is no
    candidate in the time-domain stages (unless the sim has it on: its size is refit
    there): on the variant rig the time-domain fit of a ripple soaked up coloured noise
    and drift, and stood in for a real second effect in 16 of the 19 best pairs. Its
    lines, by effect; a line judged is also a note."""
    signals, keep = b.prepared.signals, b.split.window >= 0
    lines = {}
    for name, (speed_signal, order_key) in b.model.periodic.items():
        c = next((c for c in b.effects if c.name == name), None)
        if c is None:
            continue
        if speed_signal not in signals:
            notes.append(f"{name}: {speed_signal} not recorded, its line is not judged in the frequency domain; it is "
                         f"a time-domain candidate like the others")
            continue
        params = np.repeat(b.base[None, :], 2, axis=0)
        c.apply(params[0], 0.0)
        c.apply(params[1], 1.0)
        off, on = b.evaluator.simulate(params)[:, b.sim_slice]
        line = periodic.judge(b.rig, off, on, b.rig[:, signals.index(speed_signal)], keep,
                              float(b.base[b.model.parameter_index[order_key]]), b.prepared.dt, signals, speed_signal)
        lines[name] = line
        dropped = line["ratio"] is not None and not line["present"] and not c.refit
        if dropped:
            b.effects = [e for e in b.effects if e.name != name]
        notes.append(f"{name}: {line['text']}" + ("; not a candidate in the time domain" if dropped else ""))
    return lines


def periodic_named(b: Baseline, selection: Selection, lines: dict) -> Selection:
    """Stage *periodic* (WHICH, last part): a periodic effect whose line is present, at
    SECOND_MIN_SCALE or more of the bench file's size, is named beside what the verdict
    names when the time-domain stages did not name it (they cannot place its phase: on the
    variant rig a ripple at 1.25x, its line 70x the background, read "recalibrate").
    A gap below the significance floor names nothing new: the line is in the notes."""
    verdict = selection.outcome["verdict"]
    found = {n: line for n, line in lines.items()
             if line["present"] and line["scale"] >= SECOND_MIN_SCALE and n not in selection.named}
    if not found or verdict == "no_gap":
        return selection
    effects = [n for n in selection.named if n != cand.RECALIBRATE] if verdict != "unexplained" else []
    named = effects + list(found)
    text = selection.outcome["text"].replace("; no unmodelled effect is needed", "")
    said = [f"{n}: {line['text']}, judged in the frequency domain (the sim's line drifts in phase against the "
            f"rig's: the time-domain fit cannot place it)" for n, line in found.items()]
    text = "; ".join(said) + f"; beyond it, {text}" if verdict == "unexplained" else \
        text + "".join("; and " + x for x in said)
    new_verdict = "ambiguous" if verdict == "ambiguous" else ("effect" if len(named) == 1 else "effects")
    outcome = dict(selection.outcome, verdict=new_verdict, named=named, text=text,
                   periodic={n: {k: v for k, v in line.items() if k not in ("text", "order_spectrum")}
                             for n, line in found.items()})
    return replace(selection, outcome=outcome, named=named, periodic=found, before_periodic=selection)


def fit(b: Baseline, gap: Gap, seed: int, delays: list | None = None) -> Fits:
    """Stage *fit* (WHICH, first part): each candidate alone and the recalibration of the
    nominal parameters, fitted on the training blocks; ranked by the held-out gap, with
    bootstrap intervals of the reduction and of the fitted parameters. ``delays``: the
    channel-delay candidates (:func:`.candidates.delay_candidates`), fitted on the nominal
    replay; their bootstraps draw from a stream of their own, so that the other
    candidates' figures do not depend on whether a channel lags."""
    rng, delay_rng = np.random.default_rng(seed), np.random.default_rng([seed, 2])
    scorer, sp, effect_list = b.scorer, b.split, b.effects
    delays = list(delays or [])
    fits = cand.fit_effects(b.evaluator, effect_list)
    effect_list = b.effects = _fit_shapes(b, gap, fits)
    recal = cand.fit_recalibration(b.evaluator, b.model, b.tolerances)
    all_fits = {**fits, **cand.fit_delays(scorer, b.nominal, delays), cand.RECALIBRATE: recal}
    candidate_of = {c.name: c for c in [*effect_list, *delays]}
    names = list(all_fits)
    sse_best = np.array([all_fits[n].best.sse for n in names])
    boot = _bootstrap_reduction(scorer, gap.nominal_sse, sse_best, rng)
    reductions = 1.0 - scorer.total(scorer.gaps(sse_best, sp.held_out)) / max(gap.total, 1e-300)
    order = np.argsort(-reductions, kind="stable")   # ties: the registry's order
    ranking = []
    for rank, i in enumerate(order):
        n = names[i]
        fitted = all_fits[n]
        if n != cand.RECALIBRATE:
            c = candidate_of[n]
            fitted.uncertainty = cand.bootstrap_parameters(
                fitted, c, scorer, delay_rng if isinstance(c, cand.DelayCandidate) else rng)
        after = scorer.gaps(fitted.best.sse, sp.held_out)
        ranking.append({"rank": rank + 1, "candidate": n,
                        "enters": "nominal parameters within their tolerances: " + ", ".join(b.tolerances)
                        if n == cand.RECALIBRATE
                        else candidate_of[n].enters,
                        "held_out_gap_pct": 100 * float(scorer.total(after)),
                        "held_out_reduction_pct": 100 * float(reductions[i]),
                        "reduction_ci_pct": [100 * float(x) for x in np.percentile(boot[:, i], [5, 95])],
                        "p_top": float(np.mean(np.argmax(boot, axis=1) == i)),
                        "train_loss": float(scorer.train_loss(fitted.best.sse)),
                        "refit": bool(getattr(candidate_of.get(n), "refit", False)),
                        "at_bound": dict(fitted.at_bound),
                        "scale": float(fitted.best.settings[n]) if n in fitted.best.settings else None,
                        "shape": dict(candidate_of[n].shape) if n in candidate_of else {},
                        "parameters": fitted.parameters,
                        "parameter_range_5_95": {k: list(v) for k, v in fitted.uncertainty.items()}})
    return Fits(by_name=all_fits, recalibration=recal, ranking=ranking, delays=delays)


def _fit_shapes(b: Baseline, gap: Gap, fits: dict) -> list:
    """Stage *fit*, shapes: where the best size fit leaves a significant held-out gap, the
    SHAPE_TOP candidates (by training loss) that declare shape parameters get size and
    shape fitted together (:func:`.candidates.fit_shape`); their fits in ``fits`` are
    replaced. Returns the candidate list with the shaped ones in their place. (A spool
    friction with another static/Coulomb ratio and Stribeck velocity than the bench
    file's was fitted at the right size but removed only 25 % of the gap, size alone.)"""
    held = lambda sse: float(b.scorer.total(b.scorer.gaps(sse, b.split.held_out)))   # noqa: E731
    if gap.total <= GAP_SIGNIFICANT or min(held(f.best.sse) for f in fits.values()) <= GAP_SIGNIFICANT:
        return list(b.effects)
    score = b.scorer.train_loss
    shapeable = sorted((c for c in b.effects if c.shapes), key=lambda c: score(fits[c.name].best.sse))
    shaped = {}
    for c in shapeable[:SHAPE_TOP]:
        shaped[c.name], fits[c.name] = cand.fit_shape(b.evaluator, b.model, c, fits[c.name])
    return [shaped.get(c.name, c) for c in b.effects]


def recalibration_bound_notes(recalibration, tolerances: dict) -> list[str]:
    """A note for each nominal parameter the recalibration left on an end of its tolerance
    band: the rig wants a value the bench file says it cannot have."""
    out = []
    for name, end in recalibration.at_bound.items():
        lo, hi = tolerances[name]
        out.append(f"recalibration: {name} ends on the {end} end of its tolerance band [{lo:.4g}, {hi:.4g}] "
                   f"(fitted {recalibration.parameters[name]:.4g}): the bench file's {name} looks wrong, or "
                   f"the gap is not a nominal error")
    return out


def select(b: Baseline, gap: Gap, fits: Fits, progress: bool) -> Selection:
    """Stage *select* (WHICH, second part): the verdict on the ranking; then the forward
    selection of a second effect, after a named one and where the best alone fell short
    (unexplained, or ambiguous with the runner-up) but removes a robust part of the gap:
    two effects that are each needed (a blinded case of cylinder friction and speed
    ripple: 27 % each alone, 5-95 % from 19 and 8 %)."""
    scorer, sp, effect_list, ranking, all_fits = b.scorer, b.split, b.effects, fits.ranking, fits.by_name
    outcome, chosen = _decide(ranking, gap.total, effect_list)
    if outcome["verdict"] == "ambiguous":
        pair = [next((c for c in effect_list if c.name == r["candidate"]), None) for r in ranking[:2]]
        if all(pair):   # two effects (not a delay or the recalibration): where their replays part
            params = np.stack([b.evaluator.params({c: all_fits[c.name].best.settings[c.name]}) for c in pair])
            outcome["separate"] = separating_excitation(b, [c.name for c in pair], params)
            outcome["text"] += "; " + outcome["separate"]["text"]
    pair_rows: list[dict] = []
    best_pair = None
    partial = (outcome["verdict"] in ("unexplained", "ambiguous") and ranking[0]["candidate"] != cand.RECALIBRATE
               and ranking[0]["held_out_reduction_pct"] >= 100 * MIN_REDUCTION_LOW
               and ranking[0]["reduction_ci_pct"][0] > 0.0)
    model_effect = any(c.name == ranking[0]["candidate"] for c in effect_list)
    if not (outcome["verdict"] == "effect" or partial) or not model_effect:
        # (a channel delay on top: named alone; a delay in a pair is not searched yet)
        return Selection(outcome=outcome, named=chosen, pairs=pair_rows, best_pair=None)
    first = next(c for c in effect_list if c.name == ranking[0]["candidate"])
    s1 = all_fits[first.name].best.settings[first.name]
    after1 = float(scorer.total(scorer.gaps(all_fits[first.name].best.sse, sp.held_out)))
    if after1 <= GAP_SIGNIFICANT:
        return Selection(outcome=outcome, named=chosen, pairs=pair_rows, best_pair=None)
    others = _pair_candidates(scorer, gap.nominal_sse, all_fits, first.name,
                              [c for r in ranking for c in effect_list
                               if c.name == r["candidate"] and c.name != first.name])
    grids = {}
    for c in others:
        s = all_fits[c.name].best.settings[c.name]
        grids[c.name] = (np.abs(s) if abs(s) > 1e-3 else 0.3) * np.sign(s or 1) * np.array([0.1, 0.3, 0.6, 1.0, 1.6, 3.0])
        if c.signed:
            grids[c.name] = np.concatenate([grids[c.name], -grids[c.name]])
    # a bar of its own: growing the first one's total made it step back (90 % -> 61 %)
    b.evaluator.progress.close()
    bar = Progress(cand.expected_runs([len(g) for g in grids.values()]) + 12,
                   label=f"second effect with {first.name}", enabled=progress)
    b.evaluator.progress = bar
    pair_fits = cand.fit_effects(b.evaluator, others, fixed={first: s1}, label_prefix=first.name + " + ",
                                 grids=grids)
    for name, pf in pair_fits.items():
        g = float(scorer.total(scorer.gaps(pf.best.sse, sp.held_out)))
        pair_rows.append({"effects": [first.name, name], "held_out_gap_pct": 100 * g,
                          "held_out_reduction_pct": 100 * (1 - g / gap.total),
                          "scales": {first.name: s1, name: pf.best.settings[name]},
                          "parameters": {first.name: first.values(s1), name: pf.parameters}})
    pair_rows.sort(key=lambda r: r["held_out_gap_pct"])
    best_pair = second_effect(pair_rows, 100 * after1)
    if best_pair is None:
        return Selection(outcome=outcome, named=chosen, pairs=pair_rows, best_pair=None)
    second = next(c for c in others if c.name == best_pair["effects"][1])
    # refit the first effect with the second in place (short grid around its value)
    s2 = best_pair["scales"][second.name]
    refit = cand.fit_effects(b.evaluator, [first], fixed={second: s2}, label_prefix=second.name + " + ",
                             grids={first.name: s1 * np.array([0.5, 0.75, 1.0, 1.33, 2.0])})
    g = float(scorer.total(scorer.gaps(refit[first.name].best.sse, sp.held_out)))
    if g < best_pair["held_out_gap_pct"] / 100:
        s1 = refit[first.name].best.settings[first.name]
        best_pair.update(held_out_gap_pct=100 * g, held_out_reduction_pct=100 * (1 - g / gap.total),
                         scales={first.name: s1, second.name: s2},
                         parameters={first.name: first.values(s1), second.name: second.values(s2)})
    chosen = [first.name, second.name]
    outcome = {"verdict": "effects", "named": chosen,
               "text": f"{first.name} and {second.name} together (forward selection): held-out gap "
                       f"-{best_pair['held_out_reduction_pct']:.0f} %, against "
                       f"-{ranking[0]['held_out_reduction_pct']:.0f} % for {first.name} alone"
                       + (" (neither alone explains it)" if partial else "")}
    return Selection(outcome=outcome, named=chosen, pairs=pair_rows, best_pair=best_pair)


def _joint_rows(b: Baseline, gap: Gap, fits: Fits, progress: bool) -> list[dict]:
    """Stage *joint*'s fits: the JOINT_TOP effects that do best on top of the recalibrated
    nominal values, each fitted together with them (and its shape polished), plus each
    channel's delay read against the recalibrated replay; sorted by held-out gap."""
    scorer, sp, recal = b.scorer, b.split, fits.recalibration
    held = lambda sse: float(scorer.total(scorer.gaps(sse, sp.held_out)))   # noqa: E731
    b.evaluator.progress.close()
    n_screen = sum(len(cand._grid(c)) for c in b.effects)
    n_shapes = max((len(c.shapes) for c in b.effects), default=0) if JOINT_SHAPES else 0
    b.evaluator.progress = Progress(n_screen + 2 * JOINT_TOP * cand.recalibration_runs(len(b.tolerances) + 1
                                                                                      + n_shapes, 2),
                                    label="effects with the nominal values", enabled=progress)
    top, screened = _screen_on_recalibration(b, recal)
    rows = []
    for c in top:
        s = screened[c.name]
        # two starts: the effect's best size on top of the recalibration, and the bench
        # file's typical size (a blinded cylinder friction with bulk modulus and load-valve
        # coefficient off: from its size alone, 1.2, the search ended at -25 %; from 1, at
        # -91 %)
        starts = [s] + ([float(np.sign(s) or 1.0)] if abs(abs(s) - 1.0) > 0.1 else [])
        # (its shape too, within the shape's bounds: a rig's friction curve is not the bench file's)
        fitted = min((cand.fit_recalibration(b.evaluator, b.model, b.tolerances, iterations=2,
                                             start={c.name: x}, effect=c, wide=True, shape=JOINT_SHAPES)
                      for x in starts),
                     key=lambda f: scorer.train_loss(f.best.sse))
        if c.shapes and not JOINT_SHAPES:
            # its shape polished with the nominal values and the size (LM steps from the
            # joint fit): the shape is the size fit's or the bench file's so far
            polished = cand.fit_recalibration(b.evaluator, b.model, b.tolerances, iterations=JOINT_POLISH,
                                              start=fitted.best.settings, effect=c, shape=True, pattern=False)
            if scorer.train_loss(polished.best.sse) < scorer.train_loss(fitted.best.sse):
                fitted = polished
        scale = fitted.best.settings[c.name]
        if c.shapes and f"{c.name}:{next(iter(c.shapes))}" in fitted.best.settings:
            c = c.with_shape({k: fitted.best.settings[f"{c.name}:{k}"] for k in c.shapes})
        g = held(fitted.best.sse)
        rows.append({"effect": c.name, "scale": float(scale), "held_out_gap_pct": 100 * g,
                     "held_out_reduction_pct": 100 * (1 - g / gap.total), "sse": fitted.best.sse,
                     "candidate": c, "shape": dict(c.shape),
                     "alone_gap_pct": 100 * held(fits.by_name[c.name].best.sse),
                     "parameters": {c.name: c.values(scale), cand.RECALIBRATE: dict(fitted.parameters)},
                     "at_bound": dict(fitted.at_bound)})
    rows += _delays_on_recalibration(b, gap, recal, fits)
    rows.sort(key=lambda r: r["held_out_gap_pct"])
    return rows


def joint(b: Baseline, gap: Gap, fits: Fits, selection: Selection, seed: int = 0, progress: bool = True) -> Selection:
    """Stage *joint* (WHICH, third part): a real rig never matches its datasheet, so the
    gap may hold an effect and nominal values off within their tolerances at once. Where
    the verdict leaves a significant held-out gap (unexplained, recalibrate, ambiguous, or
    one effect that leaves more than GAP_SIGNIFICANT), each of the JOINT_TOP best effects
    is fitted together with the nominal values (its scale one more coordinate of the
    recalibration's search, from the bench file's values and the effect's size alone;
    started from the recalibration alone, the search stayed near values that fitted the
    training blocks without the effect and did worse held out than the effect alone). The best is named when it
    removes MIN_REDUCTION of the gap (robustly: MIN_REDUCTION_LOW at the 5 % point of its
    bootstrap), wins the model selection against each simpler model (its held-out gap
    times 1 + JOINT_EFFECT_COMPLEXITY below the recalibration alone, the effect alone and the
    verdict so far), at SECOND_MIN_SCALE or more of the bench file's size; and the
    runner-up is not within AMBIGUOUS_MARGIN of it. The effects tried are those that do
    best on top of the recalibrated nominal values (:func:`_screen_on_recalibration`).
    A joint fit whose effect ends negligible is a recalibration, and becomes the verdict
    when it beats the one so far."""

    verdict, scorer, sp, recal = selection.outcome["verdict"], b.scorer, b.split, fits.recalibration
    held = lambda sse: float(scorer.total(scorer.gaps(sse, sp.held_out)))   # noqa: E731
    if verdict in ("effect", "ambiguous") and selection.named and any(c.name == selection.named[0] for c in b.effects):
        # (ambiguous: the gap its first candidate leaves; from the nominal gap, a joint fit that
        # ended a recalibration turned "volumetric_loss or recalibrate_nominal, 60 % vs 59 %"
        # into "recalibrate" on the variant rig's 60 s speed case)
        so_far = held(fits.by_name[selection.named[0]].best.sse)
    elif verdict == "recalibrate":
        so_far = held(recal.best.sse)
    elif verdict in ("unexplained", "ambiguous"):
        so_far = gap.total
    else:
        return selection
    recal_gap = held(recal.best.sse)
    if so_far <= GAP_SIGNIFICANT or recal_gap <= GAP_SIGNIFICANT:
        return selection
    rows = _joint_rows(b, gap, fits, progress)
    outcome = dict(selection.outcome, joint=[{k: v for k, v in r.items() if k not in ("sse", "candidate")}
                                             for r in rows])
    # a joint fit whose effect ended negligible is a recalibration alone (one that searched
    # better than the baseline's): it sets the bar the effects must clear, it names nothing
    negligible = [r for r in rows if abs(r["scale"]) < SECOND_MIN_SCALE]
    recal_gap = min([recal_gap] + [r["held_out_gap_pct"] / 100 for r in negligible])
    rows = [r for r in rows if abs(r["scale"]) >= SECOND_MIN_SCALE]
    best = rows[0] if rows else None
    if best is not None:
        robust = np.percentile(_bootstrap_reduction(scorer, gap.nominal_sse, best["sse"][None],
                                                    np.random.default_rng([seed, 3]))[:, 0], 5) >= MIN_REDUCTION_LOW
        clear = len(rows) < 2 or best["held_out_reduction_pct"] - rows[1]["held_out_reduction_pct"] >= \
            100 * AMBIGUOUS_MARGIN
        def wins() -> bool:   # the model selection against each simpler model
            return (1 + JOINT_EFFECT_COMPLEXITY) * best["held_out_gap_pct"] < 100 * min(recal_gap, so_far,
                                                                                 best["alone_gap_pct"] / 100)
        gain = wins()
        if gain:
            # ablation: the recalibration alone, searched again from the joint fit's nominal
            # values. The search over the nominal values is local and the loss rugged, so a
            # joint fit is also another start; what it finds must be the effect's doing (a
            # no-effect variant rig: drive speed ripple at 0.54 % of range against 0.82 % for
            # the recalibration; searched again from the ripple's nominal values, the
            # recalibration alone read "recalibrate", 93 % shrink)
            start = {n: v / b.model.physics[n] for n, v in best["parameters"][cand.RECALIBRATE].items()}
            ablated = cand.fit_recalibration(b.evaluator, b.model, b.tolerances, iterations=2, start=start, wide=False)
            ablated_gap = held(ablated.best.sse)
            recal_gap = min(recal_gap, ablated_gap)
            outcome["ablated_gap_pct"] = 100 * ablated_gap
            gain = wins()
    pair = _joint_pair(b, gap, best, recal_gap, so_far, seed, progress) if best is not None else None
    if pair is not None:
        outcome["joint_pair"] = {k: v for k, v in pair.items() if k not in ("sse", "candidates")}
        if pair["accepted"]:
            (c1, c2), (s1, s2) = pair["candidates"], pair["scales"]
            nominal = pair["parameters"][cand.RECALIBRATE]
            moved = ", ".join(f"{n} {v:.4g}" for n, v in nominal.items() if abs(v / b.model.physics[n] - 1.0) > 0.01)
            outcome.update(verdict="effects", named=[c1.name, c2.name], recalibrated=nominal,
                           text=f"{c1.name} and {c2.name} together, with the nominal values recalibrated within "
                                f"their tolerances ({moved or 'all within 1 % of the bench file'}; joint fit): "
                                f"held-out gap -{pair['held_out_reduction_pct']:.0f} %, against "
                                f"-{best['held_out_reduction_pct']:.0f} % for {c1.name} alone with them")
            return Selection(outcome=outcome, named=[c1.name, c2.name], pairs=selection.pairs, best_pair=None,
                             joint={"candidate": c1, "scale": s1, "also": (c2, s2),
                                    "parameters": dict(pair["parameters"])})
    if best is None or not (best["held_out_reduction_pct"] >= 100 * MIN_REDUCTION and robust and gain):
        # no effect earns its place; a joint fit that ended with a negligible effect may still be
        # the better recalibration, and better than the verdict so far (an effect named alone
        # at 3.6 % where the nominal values alone reach 0.6 %: "recalibrate", not that effect)
        better = min(negligible, key=lambda r: r["held_out_gap_pct"], default=None)
        # (against a recalibration so far: the same model, the better fit; else the penalty)
        penalty = 1.0 if verdict == "recalibrate" else 1 + JOINT_COMPLEXITY
        if better is not None and penalty * better["held_out_gap_pct"] < 100 * so_far \
                and better["held_out_reduction_pct"] >= 100 * MIN_REDUCTION:
            c = better["candidate"]
            outcome.update(verdict="recalibrate", named=[cand.RECALIBRATE],
                           text=f"recalibrating the nominal parameters within their tolerances explains it (held-out "
                                f"gap -{better['held_out_reduction_pct']:.0f} %, against -{100 * (1 - so_far / gap.total):.0f} "
                                f"% for the verdict before: {', '.join(selection.named) or 'none'}); no unmodelled "
                                f"effect is needed")
            return Selection(outcome=outcome, named=[cand.RECALIBRATE], pairs=selection.pairs, best_pair=None,
                             joint={"candidate": c, "scale": better["scale"], "parameters": dict(better["parameters"])})
        return replace(selection, outcome=outcome)
    c = best["candidate"]
    nominal = best["parameters"][cand.RECALIBRATE]
    if clear:
        moved = ", ".join(f"{n} {v:.4g}" for n, v in nominal.items() if abs(v / b.model.physics[n] - 1.0) > 0.01)
        values = ", ".join(f"{k} = {v:.4g}" for k, v in best["parameters"][c.name].items())
        outcome.update(verdict="effect", named=[c.name], recalibrated=nominal,
                       text=f"{c.name} ({values}) with the nominal values recalibrated within their tolerances "
                            f"({moved or 'all within 1 % of the bench file'}): held-out gap "
                            f"-{best['held_out_reduction_pct']:.0f} %, against -{100 * (1 - recal_gap / gap.total):.0f} % "
                            f"for the recalibration alone and -{100 * (1 - best['alone_gap_pct'] / 100 / gap.total):.0f} % "
                            f"for {c.name} alone")
    else:
        outcome.update(verdict="ambiguous", named=[c.name],
                       text=f"{c.name} or {rows[1]['effect']}, each with the nominal values recalibrated within "
                            f"their tolerances: both remove about {best['held_out_reduction_pct']:.0f} % of the "
                            f"held-out gap; this recording does not tell them apart")
        pair = [r for r in rows[:2] if isinstance(r.get("candidate"), cand.Candidate)
                and not isinstance(r["candidate"], cand.DelayCandidate)]
        if len(pair) == 2:   # two effects, each with its nominal values: where their replays part
            params = []
            for r in pair:
                p = _with_nominal(b, r["parameters"][cand.RECALIBRATE])
                r["candidate"].apply(p, r["scale"])
                params.append(p)
            outcome["separate"] = separating_excitation(b, [r["effect"] for r in pair], np.stack(params))
            outcome["text"] += "; " + outcome["separate"]["text"]
        else:
            outcome["text"] += " (record more varied excitation)"
    return Selection(outcome=outcome, named=[c.name], pairs=selection.pairs, best_pair=None,
                     joint={"candidate": c, "scale": best["scale"], "parameters": dict(best["parameters"])})


def _joint_pair(b: Baseline, gap: Gap, best: dict, recal_gap: float, so_far: float, seed: int,
                progress: bool) -> dict | None:
    """Stage joint's pairs (issue 25 item 4): the best effect with the nominal values and
    each of the JOINT_TOP - 1 effects that do best on top of its fit, all refit together
    (both sizes and the nominal values: LM steps from the best one's fit and the second
    one's best size on top of it). Stage select's pairs fit a second effect with the first
    frozen and no recalibration; on a rig whose nominal values are off, the first one has
    soaked up part of the second there.
    The best pair is accepted by the model selection: its held-out gap x (1 +
    JOINT_COMPLEXITY)^2 below the best single's x (1 + JOINT_COMPLEXITY) and below the
    recalibration alone and the verdict so far; both sizes at SECOND_MIN_SCALE or more;
    and the second effect removes MIN_REDUCTION_LOW of what the single leaves in 95 % of
    the bootstrap resamples. Returns the best pair's row (``accepted`` says whether it
    won), or None where there is no pair to try."""
    held = lambda sse: float(b.scorer.total(b.scorer.gaps(sse, b.split.held_out)))   # noqa: E731
    single = best["held_out_gap_pct"] / 100
    c1 = best["candidate"]
    if single <= GAP_SIGNIFICANT or isinstance(c1, cand.DelayCandidate):
        return None
    b.evaluator.progress.close()
    n = len(b.tolerances) + 2
    others = [c for c in b.effects if c.name != c1.name]
    b.evaluator.progress = Progress(sum(len(cand._grid(c)) for c in others)
                                    + (JOINT_TOP - 1) * (len(JOINT_PAIR_ZOOM) + 1 + JOINT_PAIR_STEPS * (n + 4)),
                                    label=f"effect pairs with {c1.name}", enabled=progress)
    start = {name: v / b.model.physics[name] for name, v in best["parameters"][cand.RECALIBRATE].items()}
    start[c1.name] = best["scale"]
    on_best = _with_nominal(b, best["parameters"][cand.RECALIBRATE])
    c1.apply(on_best, best["scale"])
    # every other effect's size on top of the best one's fit (its log grid, one batched run),
    # the JOINT_TOP - 1 best refit: the second effect is the one that does best beside the
    # first (the runners-up alone with the nominal values missed a flow force beside a
    # feedback offset), and its size fitted alone holds what the first explains (a speed
    # ripple at 8.7x, hidden at 1.6x beside a spool friction; the LM from there stayed at
    # 8.9x and did worse held out than the spool friction alone)
    screened = _grid_screen(b, on_best, others)
    others = sorted(others, key=lambda c: float(b.scorer.train_loss(screened[c.name].sse)))
    screen = {c.name: {"scale": screened[c.name].settings[c.name],
                       "train_loss": float(b.scorer.train_loss(screened[c.name].sse))} for c in others}
    others = others[:JOINT_TOP - 1]
    pairs = []
    for c2 in others:
        # (its size zoomed in around the grid's best: the LM from the grid point seldom moved it)
        s2 = screened[c2.name].settings[c2.name]
        zoom = []
        for factor in JOINT_PAIR_ZOOM:
            q = on_best.copy()
            c2.apply(q, s2 * factor)
            zoom.append((c2.name, {c2.name: s2 * factor}, q))
        screened[c2.name] = min([screened[c2.name]] + b.evaluator.run(zoom, partial=True),
                                key=lambda e: float(b.scorer.train_loss(e.sse)))
        fitted = cand.fit_recalibration(b.evaluator, b.model, b.tolerances, iterations=JOINT_PAIR_STEPS,
                                        start=dict(start, **screened[c2.name].settings), effect=c1, also=c2,
                                        pattern=False)
        s1, s2 = fitted.best.settings[c1.name], fitted.best.settings[c2.name]
        g = held(fitted.best.sse)
        pairs.append({"effects": [c1.name, c2.name], "candidates": [c1, c2], "scales": [float(s1), float(s2)],
                      "held_out_gap_pct": 100 * g, "held_out_reduction_pct": 100 * (1 - g / gap.total),
                      "sse": fitted.best.sse,
                      "parameters": {c1.name: c1.values(s1), c2.name: c2.values(s2),
                                     cand.RECALIBRATE: dict(fitted.parameters)}})
    pair = min(pairs, key=lambda q: q["held_out_gap_pct"])
    g = pair["held_out_gap_pct"] / 100
    k = 1 + JOINT_COMPLEXITY
    beyond = np.percentile(_bootstrap_reduction(b.scorer, best["sse"], pair["sse"][None],
                                                np.random.default_rng([seed, 5]))[:, 0], 5)
    pair["second_removes_5pct"] = float(100 * beyond)
    pair["screen"] = screen
    pair["tried"] = [{k: q[k] for k in ("effects", "scales", "held_out_gap_pct")} for q in pairs]
    pair["single_train_loss"] = float(b.scorer.train_loss(best["sse"]))
    pair["accepted"] = bool(min(abs(x) for x in pair["scales"]) >= SECOND_MIN_SCALE
                            and k * k * g < k * single and k * k * g < min(recal_gap, so_far)
                            and beyond >= MIN_REDUCTION_LOW)
    return pair


def _delays_on_recalibration(b: Baseline, gap: Gap, recal: cand.Fit, fits: Fits) -> list[dict]:
    """Stage joint's channel delays: each channel's own lag read again against the
    recalibrated replay, and a delay fitted on top of it for each channel that lags
    clearly (:func:`delay_channels`). A delay on one channel of a rig whose nominal values
    are off is hidden in the nominal replay's gap (a swash-angle transducer 5 ms late read
    -0.1 ms against the nominal sim, whose swash angle was off by more). No solver run but one."""
    held = lambda sse: float(b.scorer.total(b.scorer.gaps(sse, b.split.held_out)))   # noqa: E731
    replay = b.evaluator.simulate(_with_nominal(b, recal.parameters)[None, :])[0]
    _lags, channels = _lagging_channels(b, replay)
    rows = []
    for c in cand.delay_candidates(b.prepared.signals, channels, b.prepared.dt):
        fitted = cand.fit_delays(b.scorer, replay, [c])[c.name]
        g = held(fitted.best.sse)
        rows.append({"effect": c.name, "scale": float(fitted.best.settings[c.name]), "held_out_gap_pct": 100 * g,
                     "held_out_reduction_pct": 100 * (1 - g / gap.total), "sse": fitted.best.sse,
                     "candidate": c, "shape": {},
                     "alone_gap_pct": 100 * (held(fits.by_name[c.name].best.sse) if c.name in fits.by_name else gap.total),
                     "parameters": {c.name: fitted.parameters, cand.RECALIBRATE: dict(recal.parameters)},
                     "at_bound": {}})
    return rows


def _lagging_channels(b: Baseline, replay: np.ndarray) -> tuple[list, list[str]]:
    """Each channel's own lag against ``replay`` (T-1, n_signals) and the channels that get
    a delay candidate there (:func:`delay_channels`)."""
    lags = metrics.channel_lags(b.prepared.signals, b.rig, replay[b.sim_slice], b.prepared.dt, b.split.window >= 0)
    return lags, delay_channels([{"signal": c.signal, "lag_ms": 1e3 * c.lag_s, "clear": c.clear} for c in lags])


def _with_nominal(b: Baseline, values: dict[str, float]) -> np.ndarray:
    """The nominal parameter vector with the recalibrated ``values`` [SI] put in."""
    p = b.base.copy()
    for name, value in values.items():
        p[b.model.parameter_index[name]] = value
    return p


def _screen_on_recalibration(b: Baseline, recal: cand.Fit) -> tuple[list, dict[str, float]]:
    """Which effects stage joint refits: each effect's log grid on top of the recalibrated
    nominal values (one batched run), ranked by training loss; the JOINT_TOP best and each
    one's best scale. (Ranked by the effects alone, the nominal error hid the right one: a
    swash friction was not among the first five alone on a rig with its drive time
    constant and spring pretension off.)"""
    best = _grid_screen(b, _with_nominal(b, recal.parameters), b.effects)
    loss = {n: float(b.scorer.train_loss(e.sse)) for n, e in best.items()}
    order = sorted(b.effects, key=lambda c: loss[c.name])   # (stable: ties keep the registry's order)
    return order[:JOINT_TOP], {n: e.settings[n] for n, e in best.items()}


def _grid_screen(b: Baseline, p: np.ndarray, effects: list) -> dict[str, cand.Evaluation]:
    """Each of ``effects`` over its log grid on top of the parameter vector ``p`` (one
    batched run): its best evaluation by training loss (the first of equal ones), by name."""
    labelled = []
    for c in effects:
        for scale in cand._grid(c):
            q = p.copy()
            c.apply(q, float(scale))
            labelled.append((c.name, {c.name: float(scale)}, q))
    best: dict[str, cand.Evaluation] = {}
    for e in b.evaluator.run(labelled, partial=True):
        name = next(iter(e.settings))
        if name not in best or b.scorer.train_loss(e.sse) < b.scorer.train_loss(best[name].sse):
            best[name] = e
    return best


def channel_delays(b: Baseline, gap: Gap, fits: Fits, selection: Selection) -> Selection:
    """Stage *delays* (WHICH, last part): each channel's own lag read again against the sim
    with what the verdict names (the nominal values recalibrated, an effect), and a delay
    named beside it on a channel whose lag is clear there, where one of DELAY_MIN_S or
    more removes DELAY_CHANNEL_GAIN of that channel's held-out gap. A delay acts on one
    channel: judged on the whole gap, a 3.4 ms swash-angle delay on a variant rig with
    seven nominal values off removed 3 % of it (the other channels' remainder) and
    "recalibrate" hid it; on the swash angle, fitted at 3.25 ms, it took that channel's
    gap from 1.03 to 0.63 % of range (39 %), its lag clear (2.5 ms). The variant rig's
    no-effect cases had no clear lag and fitted delays under 1 ms."""
    verdict = selection.outcome["verdict"]
    if verdict in ("no_gap", "unexplained"):
        return selection
    replay, _ = _named_replay(b, fits, selection)
    if replay is None:
        return selection
    sc, held = b.scorer, b.split.held_out
    lags, channels = _lagging_channels(b, replay)
    channels = [n for n in channels if f"{cand.DELAY}:{n}" not in selection.named]
    # a sensor delays its own channel; a dynamic slower than modelled delays the channels
    # downstream too: no delay is named where another channel lags half as much or more and
    # shifting it helps it as well (flow forces on a variant rig: swash angle 4.2 ms, and
    # control pressure 3.6, drive torque 4.1, pump flow 3.3 ms, their residuals 27-43 %
    # smaller shifted; the true delays: the other channels' lags under 0.8 ms, or not helped)
    lag_of = {c.signal: c for c in lags}
    dynamic = {n: [c.signal for c in lags if c.signal != n and c.lag_s >= DELAY_SHARED * lag_of[n].lag_s
                   and c.residual_ratio <= DELAY_SHARED_RATIO] for n in channels}
    channels = [n for n in channels if not dynamic[n]]
    before = sc.gaps(sc.window_sse(replay), held)
    found = []
    for c in cand.delay_candidates(b.prepared.signals, channels, b.prepared.dt):
        fitted = cand.fit_delays(sc, replay, [c])[c.name]
        samples = float(fitted.best.settings[c.name])
        after = sc.gaps(fitted.best.sse, held)
        if samples * b.prepared.dt >= DELAY_MIN_S and before[c.column] > GAP_SIGNIFICANT and \
                after[c.column] <= (1 - DELAY_CHANNEL_GAIN) * before[c.column]:
            found.append((c, samples, float(before[c.column]), float(after[c.column])))
    if not found:
        return selection
    effects = [n for n in selection.named if n != cand.RECALIBRATE]
    named = effects + [c.name for c, *_ in found]
    text = selection.outcome["text"].replace("; no unmodelled effect is needed", "") + "".join(
        f"; and {c.name.split(':', 1)[1]} lags {1e3 * x * b.prepared.dt:.1f} ms on its own (a sensor or transport "
        f"delay of that channel): its held-out gap {100 * g0:.2f} -> {100 * g1:.2f} % of range" for c, x, g0, g1 in found)
    outcome = dict(selection.outcome, verdict="effect" if len(named) == 1 else "effects", named=named, text=text,
                   channel_delays={c.name: {"delay_s": x * b.prepared.dt, "channel_gap_before_pct": 100 * g0,
                                            "channel_gap_after_pct": 100 * g1} for c, x, g0, g1 in found})
    return replace(selection, outcome=outcome, named=named, delays=[(c, x) for c, x, *_ in found],
                   before_delays=selection)


def separating_excitation(b: Baseline, names: list[str], params: np.ndarray) -> dict:
    """Where two explanations this recording does not tell apart would part: both replayed
    (``params``: their two parameter vectors, each effect at its fitted size), their
    difference per signal in units of that signal's sensor noise, over the whole recording
    and in each of the plant's operating regimes (:meth:`DiagnosisModel.regimes`). The
    regime where they differ most is what to record more of; if they differ by less than
    the noise everywhere, no stretch of this recording separates them."""
    sims = b.evaluator.simulate(params)[:, b.sim_slice]
    keep = b.split.window >= 0                      # past the warm-up
    signals = b.prepared.signals
    ratio = (sims[0] - sims[1]) / np.maximum(b.noise, 1e-9 * b.scale)   # [noise std]
    overall = np.sqrt(np.mean(ratio[keep] ** 2, axis=0))
    labels = b.model.regimes({s: b.rig[:, j] for j, s in enumerate(signals)}, b.inputs, b.prepared.dt)
    best = None
    for variable, lab in labels.items():
        for value in dict.fromkeys(lab[keep]):
            mask = keep & (lab == value)
            if mask.mean() < where.MIN_FRACTION:
                continue
            rms = np.sqrt(np.mean(ratio[mask] ** 2, axis=0))
            j = int(np.argmax(rms))
            if best is None or rms[j] > best["noise_multiple"]:
                best = {"variable": variable, "regime": str(value), "signal": signals[j],
                        "noise_multiple": float(rms[j]), "fraction": float(mask.sum() / keep.sum())}
    j = int(np.argmax(overall))
    out = {"effects": list(names), "signal": signals[j], "noise_multiple": float(overall[j]),
           "regime": best}
    if best is None or best["noise_multiple"] < 1.0:
        out["text"] = (f"their replays differ by at most {max(overall[j], best['noise_multiple'] if best else 0):.2f}x "
                       f"the sensor noise on any signal in any regime of this recording: none of it separates "
                       f"them; record others (a wider range of pressure, speed and load, faster steps)")
    else:
        out["text"] = (f"they differ most in {best['signal']} where {best['variable']} = {best['regime']} "
                       f"({best['noise_multiple']:.1f}x the sensor noise there, {100 * best['fraction']:.0f} % "
                       f"of this recording; {overall[j]:.1f}x over all of it, in {signals[j]}): record more "
                       f"of that regime to tell them apart")
    return out


def _named_replay(b: Baseline, fits: Fits, selection: Selection) -> tuple[np.ndarray | None, dict]:
    """The replay (T-1, n_signals) of the sim with what ``selection`` names (before stage
    delays), and the named parameters; None where nothing is named."""
    effect_list, all_fits, chosen = b.effects, fits.by_name, selection.named
    verdict = selection.outcome["verdict"]
    p_after, after_sim, parameters = None, None, {}
    if selection.joint is not None:
        j = selection.joint
        p_after = _with_nominal(b, j["parameters"][cand.RECALIBRATE])
        j["candidate"].apply(p_after, j["scale"])
        if "also" in j:   # (a pair fitted together with the nominal values)
            j["also"][0].apply(p_after, j["also"][1])
        parameters = j["parameters"]
        if isinstance(j["candidate"], cand.DelayCandidate):   # (a delay moves the replay's outputs)
            after_sim = cand.delayed(b.evaluator.simulate(p_after[None, :])[0], j["candidate"].column, j["scale"])
            p_after = None
    elif verdict == "effects":
        settings = {next(c for c in effect_list if c.name == n): s for n, s in selection.best_pair["scales"].items()}
        p_after = b.evaluator.params(settings)
        parameters = selection.best_pair["parameters"]
    elif verdict in ("effect", "ambiguous") and chosen[0].startswith(cand.DELAY + ":"):
        c = next(c for c in fits.delays if c.name == chosen[0])
        after_sim = cand.delayed(b.nominal, c.column, all_fits[c.name].best.settings[c.name])
        parameters = {c.name: all_fits[c.name].parameters}
    elif verdict in ("effect", "ambiguous"):
        c = next(c for c in effect_list if c.name == chosen[0])
        p_after = b.evaluator.params({c: all_fits[c.name].best.settings[c.name]})
        parameters = {c.name: all_fits[c.name].parameters}
    elif verdict == "recalibrate":
        p_after = _with_nominal(b, fits.recalibration.parameters)
        parameters = {cand.RECALIBRATE: fits.recalibration.parameters}
    if p_after is not None:
        after_sim = b.evaluator.simulate(p_after[None, :])[0]
    return after_sim, parameters


def how_far(b: Baseline, gap: Gap, fits: Fits, selection: Selection) -> HowFar:
    """Stage *how far* (HOW FAR): the sim with what was named, replayed and scored on the
    held-out blocks against the nominal sim's gap."""
    chosen = selection.named
    # (a periodic effect named in stage periodic is not in the replay: its phase is the sim's own)
    timed = selection.before_periodic or selection
    after_sim, parameters = _named_replay(b, fits, timed.before_delays or timed)
    if after_sim is None and timed.delays:
        after_sim = b.nominal
    for c, samples in timed.delays:   # (stage delays: on top of the verdict's replay)
        after_sim = cand.delayed(after_sim, c.column, samples)
        parameters = dict(parameters, **{c.name: c.values(samples)})
    figures = {"before_pct": 100 * gap.total,
               "before_per_signal_pct": {s: 100 * float(g) for s, g in zip(b.prepared.signals, gap.held_out)}}
    if after_sim is None:
        return HowFar(figures=figures, after=None)
    after_held = b.scorer.gaps(b.scorer.window_sse(after_sim), b.split.held_out)
    after_total = float(b.scorer.total(after_held))
    figures.update(after_pct=100 * after_total, shrink_pct=100 * (1 - after_total / max(gap.total, 1e-300)),
                   after_per_signal_pct={s: 100 * float(g) for s, g in zip(b.prepared.signals, after_held)},
                   added=chosen, parameters=parameters,
                   parameter_range_5_95={n: next((r["parameter_range_5_95"] for r in fits.ranking
                                                  if r["candidate"] == n), {}) for n in chosen})
    if selection.periodic:
        figures["periodic"] = {n: {"scale": line["scale"], "line_to_background": line["ratio"],
                                   "in_replay": False} for n, line in selection.periodic.items()}
    return HowFar(figures=figures, after=after_sim[b.sim_slice])


def diagnose(recording_path: str | Path | dict, config: str | Path = "ep_bench/bench.yaml", effects: list[str] | None = None,
             candidates: list[str] | None = None, block_s: float = 4.0, window_s: float = 1.0,
             warmup_s: float = 0.5, progress: bool = True, seed: int = 0, time_base: str = "stamps",
             partial: bool = False, fit_horizon_s: float | None = FIT_HORIZON_S) -> Diagnosis:
    """Diagnose the gap between a rig recording and the sim: the stages above in order
    (prepare, noise floor, locate, gap, fit, select, how far), then the report's data.

    Args:
        recording_path: CSV (bag_to_csv), rosbag2 bag directory, or columns (dict).
        config: bench file of the sim (nominal parameters, effects on, effect magnitudes).
        effects: override the bench file's ``enabled_effects`` (the sim as it stands).
        candidates: effects to consider (default: every model effect of the registry; those the
            sim has on are refit, scale 1 being the bench file's size).
        block_s: length of the alternating training / held-out blocks [s].
        window_s: bootstrap unit [s]; warmup_s: start of the replay not scored [s].
        time_base: ``stamps`` or ``index`` (see :func:`.recording.prepare`).
        partial: a damaged bag's intact messages only; what is left out is in the notes.
        fit_horizon_s: the fits train on the training blocks that start before it [s] (their
            searches replay up to there only), the verdict reads every held-out block; None:
            every training block.

    Raises:
        DiagnosisError: unreadable recording, missing signals, wrong units, too short.
    """
    started = _time.monotonic()
    from hydraulics_sim.plants import plant_files

    raw = load_yaml(config)
    try:
        model = model_for(raw, str(config), effects)
    except ValueError as error:   # (a plant's bench file check)
        raise DiagnosisError(str(error)) from None
    signals = plant_files(model.plant).signals
    table = load_signal_table(signals)
    tolerances = cand.tolerances(raw, model, str(config))
    notes: list[str] = []
    columns, source = load_recording(recording_path, partial, notes, signals)
    b = prepare(columns, source, model, candidates, block_s, window_s, warmup_s, time_base, notes, tolerances,
                table, fit_horizon_s)
    noise_floor(b, seed)
    loc = locate(b)
    notes += channel_lag_notes(loc["channel_lags"])
    gap = nominal_gap(b, notes)
    lines = periodic_lines(b, notes)
    b.evaluator.progress = Progress(cand.expected_runs([len(cand._grid(c)) for c in b.effects])
                                    + sum(cand.shape_runs(len(c.shapes)) for c in
                                          sorted(b.effects, key=lambda c: -len(c.shapes))[:SHAPE_TOP])
                                    + cand.recalibration_runs(len(b.tolerances)),
                                    enabled=progress)
    fits = fit(b, gap, seed, cand.delay_candidates(b.prepared.signals, delay_channels(loc["channel_lags"]),
                                                   b.prepared.dt))
    notes += recalibration_bound_notes(fits.recalibration, b.tolerances)
    selection = channel_delays(b, gap, fits, joint(b, gap, fits, select(b, gap, fits, progress), seed, progress))
    selection = periodic_named(b, selection, lines)
    b.evaluator.progress.close()
    far = how_far(b, gap, fits, selection)
    traces = {"time": b.time_axis, "rig": b.rig, "nominal": b.nominal[b.sim_slice], "inputs": b.inputs,
              "held_out_mask": np.isin(b.split.window, b.split.held_out), "scale": b.scale,
              "where_spectrum": loc["spectrum"],
              "map_axis": b.model.map_axis({name: b.rig[:, j] for j, name in enumerate(b.prepared.signals)}),
              "pressure_signal": b.model.pressure_signal, "table": b.table, "periodic": lines}
    if far.after is not None:
        traces["after"] = far.after
    sp = b.split
    outcome = {**selection.outcome, "pairs": selection.pairs,
               # every line judged in stage periodic, present or not, named by it or not
               "lines": {n: {k: v for k, v in line.items() if k not in ("text", "order_spectrum")}
                         for n, line in lines.items()}}
    if outcome["verdict"] != "ambiguous" and "separate" in outcome:   # a later stage settled it
        outcome["text"] = outcome["text"].replace("; " + outcome.pop("separate")["text"], "")
    return Diagnosis(source=source, config=str(config), duration_s=float(b.prepared.time[-1]), dt=b.prepared.dt,
                     signals=b.prepared.signals, unused_signals=b.prepared.unused, alignment=b.alignment,
                     noise={s: float(v) for s, v in zip(b.prepared.signals, b.noise)}, where=loc,
                     ranking=fits.ranking, outcome=outcome,
                     how_far=far.figures, notes=notes, wall_s=_time.monotonic() - started,
                     split={"block_s": block_s, "window_s": window_s, "warmup_s": warmup_s,
                            "fit_horizon_s": fit_horizon_s,
                            "train_windows": int(sp.train.size), "held_out_windows": int(sp.held_out.size),
                            "rule": "alternating blocks: even blocks train, odd blocks held out",
                            "excitation_difference": _excitation_difference(b.inputs, sp, b.model, b.table)},
                     traces=traces)


def second_effect(pair_rows: list[dict], after_first_pct: float) -> dict | None:
    """The pair to name, from ``pair_rows`` sorted best first (held-out gap [% of range]),
    or None. ``after_first_pct``: the held-out gap the first effect leaves alone.

    The best pair must bring its second effect at SECOND_MIN_SCALE or more of the bench
    file's magnitude, remove SECOND_GAIN of what the first leaves, and MIN_REDUCTION of the
    whole gap. A best pair whose second effect is negligible says that the first fit's
    slack, not an effect, is what is left: then no pair is named, not the next best one
    (a blinded single dead-band case: a feedback offset at 0.002x did best, a flow force at
    0.053x next; which of the two came first, and whether the first fit left that slack at
    all, changed with the host's libm)."""
    if not pair_rows:
        return None
    best = pair_rows[0]
    if abs(best["scales"][best["effects"][1]]) < SECOND_MIN_SCALE:
        return None
    if best["held_out_gap_pct"] < (1 - SECOND_GAIN) * after_first_pct and \
            best["held_out_reduction_pct"] >= 100 * MIN_REDUCTION:
        return best
    return None


def _pair_candidates(scorer: metrics.Scorer, nominal_sse: np.ndarray, fits: dict, first: str,
                     others: list) -> list:
    """The PAIR_CANDIDATES effects to try beside ``first``: those whose fit alone best
    explains the gap ``first`` leaves, signal by signal, on the training windows (the
    held-out ones decide). A signal's gain (nominal gap^2 - the candidate's gap^2) counts
    with the share of its gap that ``first`` leaves: (left / nominal)^2. Ranking by the
    total gap alone picked effects that shave the signals ``first`` already explains; a
    blinded case of entrained air and torque loss left its whole residual in the drive
    torque, and torque loss, 7th by the total, was never tried."""
    train = scorer.split.train
    before = scorer.gaps(nominal_sse, train) ** 2
    left = scorer.gaps(fits[first].best.sse, train) ** 2
    weight = np.divide(left, before, out=np.zeros_like(left), where=before > 0.0)
    score = {c.name: float(np.sum(weight * (before - scorer.gaps(fits[c.name].best.sse, train) ** 2)))
             for c in others}
    return sorted(others, key=lambda c: -score[c.name])[:PAIR_CANDIDATES]   # (stable: ties keep the ranking's order)


def _bootstrap_reduction(scorer: metrics.Scorer, nominal_sse: np.ndarray, sse_best: np.ndarray,
                         rng: np.random.Generator) -> np.ndarray:
    """(BOOTSTRAP, n_candidates) held-out reductions over resampled held-out windows."""
    held = scorer.split.held_out
    out = np.empty((BOOTSTRAP, sse_best.shape[0]))
    for b in range(BOOTSTRAP):
        idx = held[rng.integers(0, held.size, held.size)]
        g0 = scorer.total(scorer.gaps(nominal_sse, idx))
        g = scorer.total(scorer.gaps(sse_best, idx))
        out[b] = 1.0 - g / max(g0, 1e-300)
    return out


def _decide(ranking: list[dict], before_total: float, effect_list) -> tuple[dict, list[str]]:
    best = ranking[0]
    if before_total < GAP_SIGNIFICANT:
        return ({"verdict": "no_gap", "named": [],
                 "text": f"the sim agrees with the rig within sensor noise (held-out gap {100 * before_total:.3f} % "
                         f"of range, threshold {100 * GAP_SIGNIFICANT:.2f} %): no effect to add"}, [])
    robust = best["reduction_ci_pct"][0] >= 100 * MIN_REDUCTION_LOW or best["p_top"] >= 0.9
    if best["held_out_reduction_pct"] < 100 * MIN_REDUCTION or not robust:
        return ({"verdict": "unexplained", "named": [],
                 "text": f"no candidate explains it: the best, {best['candidate']}, removes only "
                         f"{best['held_out_reduction_pct']:.0f} % of the held-out gap "
                         f"(5-95 %: {best['reduction_ci_pct'][0]:.0f} to {best['reduction_ci_pct'][1]:.0f} %)"}, [])
    if best["candidate"] == "recalibrate_nominal":
        return ({"verdict": "recalibrate", "named": [best["candidate"]],
                 "text": f"recalibrating the nominal parameters within their tolerances explains it (held-out gap "
                         f"-{best['held_out_reduction_pct']:.0f} %); no unmodelled effect is needed"
                         + "".join(f"; {n} sits on the {e} end of its tolerance: the bench file's {n} looks wrong"
                                   for n, e in best.get("at_bound", {}).items())}, [best["candidate"]])
    second = ranking[1]
    if (best["held_out_reduction_pct"] - second["held_out_reduction_pct"] < 100 * AMBIGUOUS_MARGIN
            and best["p_top"] < 0.7):
        return ({"verdict": "ambiguous", "named": [best["candidate"]],
                 "text": f"{best['candidate']} or {second['candidate']}: both remove about "
                         f"{best['held_out_reduction_pct']:.0f} % of the held-out gap; the excitation in this "
                         f"recording does not tell them apart (record more varied excitation)"}, [best["candidate"]])
    values = ", ".join(f"{k} = {v:.4g}" for k, v in best["parameters"].items())
    if best.get("refit"):   # on in the sim already: the rig shows another size of it
        values = f"on in the sim, but the rig shows {best['scale']:.3g} x the bench file's size: {values}"
    return ({"verdict": "effect", "named": [best["candidate"]],
             "text": f"{best['candidate']} ({values}): held-out gap -{best['held_out_reduction_pct']:.0f} % "
                     f"(5-95 %: {best['reduction_ci_pct'][0]:.0f} to {best['reduction_ci_pct'][1]:.0f} %, "
                     f"top in {100 * best['p_top']:.0f} % of bootstrap resamples)"}, [best["candidate"]])


def _excitation_difference(inputs: np.ndarray, sp: metrics.Split, model: DiagnosisModel, table) -> dict:
    """How the training and held-out commands differ: RMS rate of change of the plant's
    first excitation command (the EP bench: the valve voltage; steps give large, smooth
    sweeps small) and its std, per split. A step: a change of more than 1/960 of the
    command's range in one sample (0.05 V of the valve's 48 V)."""
    name = model.excitation[0][0] if model.excitation else model.inputs[0]
    signal = table.by_name(name)
    v = inputs[:, model.inputs.index(name)]
    rate = np.abs(np.diff(v, prepend=v[0]))
    step = (signal.maximum - signal.minimum) / 960.0
    out = {}
    for split_name, windows in (("train", sp.train), ("held_out", sp.held_out)):
        m = np.isin(sp.window, windows)
        out[split_name] = {f"{name}_std_{signal.unit}": float(np.std(v[m])),
                           f"{name}_step_fraction": float(np.mean(rate[m] > step))}
    return out
