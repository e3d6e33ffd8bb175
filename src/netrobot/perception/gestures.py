"""Head nods, head shakes and pointing from body motion: continuous HMMs, as Calinon and
Billard's social-cues paper does it (``../shared/reference/social-cues-hmm.txt``).

* :func:`window_features`: a window of :class:`~netrobot.perception.body.BodyFrame` at a
  fixed rate -> one observation per frame: head yaw and pitch velocity, their offsets from
  the window's mean, and the more raised arm's reach and lift (no position, no heading: a
  nod is a nod wherever one stands).
* :class:`GestureRecognizer` (fit/predict, no I/O): one ``hmmlearn`` ``GaussianHMM`` with
  full covariances per gesture; the number of states is chosen by BIC over Gaussian mixtures
  of the class's frames, and the chosen mixture initialises the HMM (means, covariances),
  which Baum-Welch then trains. A window is the gesture whose model explains it best, if
  that model's per-frame log-likelihood clears an **absolute** threshold (the window is like
  the gesture) and beats the runner-up by a **relative** margin (and unlike the others);
  otherwise ``none``.
* :class:`GestureTracker` (step/update): one person's body frames as they arrive,
  resampled to the model's rate; a window every ``hop`` frames; a gesture starts when two
  windows in a row agree and ends when two say ``none``.
"""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from netrobot.perception.body import BodyFrame

GESTURE_KINDS = ("nod", "shake", "point")
NONE = "none"
RATE_HZ = 15.0
"""Frames per second the models see (skeletons at any rate are resampled to it)."""
WINDOW_S = 1.2
"""Seconds per window: a nod or shake cycle and a half at the slowest tempo."""


def resample(frames: Sequence[BodyFrame], rate_hz: float = RATE_HZ) -> np.ndarray:
    """Per-frame features (``BodyFrame.features``) at ``rate_hz`` by linear interpolation,
    shape ``(n, 4)``; empty for fewer than two frames."""
    if len(frames) < 2:
        return np.zeros((0, 4))
    t = np.array([f.stamp_ns for f in frames], dtype=float) / 1e9
    x = np.array([f.features() for f in frames])
    x[:, 0] = np.unwrap(x[:, 0])
    grid = np.arange(t[0], t[-1] + 1e-9, 1.0 / rate_hz)
    return np.column_stack([np.interp(grid, t, x[:, k]) for k in range(x.shape[1])])


def window_features(raw: np.ndarray, rate_hz: float = RATE_HZ) -> np.ndarray:
    """Observations of one window of resampled features (``resample``): shape ``(n - 1, 6)``:
    yaw and pitch velocity (rad/s), yaw and pitch minus the window mean, reach, lift."""
    if len(raw) < 2:
        return np.zeros((0, 6))
    if len(raw) >= 3:  # joint noise: a 3-frame moving average before differentiating
        raw = np.vstack([raw[:1], (raw[:-2] + raw[1:-1] + raw[2:]) / 3, raw[-1:]])
    velocity = np.diff(raw[:, :2], axis=0) * rate_hz
    centred = raw[1:, :2] - raw[:, :2].mean(axis=0)
    return np.column_stack([velocity, centred, raw[1:, 2:4]])


def labelled_windows(frames: Sequence[BodyFrame], start_ns: int, end_ns: int, *,
                     rate_hz: float = RATE_HZ, window_s: float = WINDOW_S,
                     hop_s: float = 0.2) -> list[np.ndarray]:
    """Training windows of a labelled span: every ``window_s`` window (``hop_s`` apart) that
    lies mostly (80 %) inside ``[start_ns, end_ns]``; at least the centred one."""
    inside = [f for f in frames if start_ns - 0.2 * window_s * 1e9 <= f.stamp_ns
              <= end_ns + 0.2 * window_s * 1e9]
    raw = resample(inside, rate_hz)
    n = round(window_s * rate_hz) + 1
    if len(raw) < n:
        return [window_features(raw, rate_hz)] if len(raw) > 2 else []
    step = max(1, round(hop_s * rate_hz))
    return [window_features(raw[i:i + n], rate_hz) for i in range(0, len(raw) - n + 1, step)]


def _energy(window: np.ndarray) -> np.ndarray:
    """How much a window moves: head speed (RMS rad/s) and the arm's highest reach + lift.
    Windows below the gate (half the 2 % quantile of the gestures') are ``none`` at once:
    most of a shop's windows are people standing still, and scoring them is the cost."""
    return np.array([float(np.sqrt(np.mean(window[:, 0] ** 2 + window[:, 1] ** 2))),
                     float(np.max(window[:, 4] + window[:, 5])) + 1.0])


@dataclass(frozen=True)
class ForwardScorer:
    """The log-likelihood of a fitted ``GaussianHMM`` (full covariances) by the forward
    algorithm on precomputed Cholesky factors: what ``hmmlearn``'s ``score`` returns, in a
    tenth of the time (its per-call checks and factorisations dominate on 18-frame windows,
    and a shop has every customer's window five times a second)."""

    log_start: np.ndarray
    trans: np.ndarray
    means: np.ndarray
    inv_chol: np.ndarray
    """Per state, the inverse of the covariance's lower Cholesky factor."""
    log_norm: np.ndarray
    """Per state, -(d log 2 pi + log det covariance) / 2."""

    @classmethod
    def of(cls, hmm: object) -> ForwardScorer:
        covars = np.asarray(hmm.covars_)  # type: ignore[attr-defined]
        chol = np.linalg.cholesky(covars)
        inv = np.linalg.inv(chol)
        d = covars.shape[-1]
        logdet = 2 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
        with np.errstate(divide="ignore"):
            return cls(np.log(hmm.startprob_), np.asarray(hmm.transmat_),  # type: ignore[attr-defined]
                       np.asarray(hmm.means_), inv,  # type: ignore[attr-defined]
                       -0.5 * (d * math.log(2 * math.pi) + logdet))

    def score(self, x: np.ndarray) -> float:
        """log p(x) of a sequence ``x`` (frames x features)."""
        diff = x[None, :, :] - self.means[:, None, :]          # (K, T, d)
        z = np.einsum("kij,ktj->kti", self.inv_chol, diff)    # (K, T, d)
        frame = (self.log_norm[:, None] - 0.5 * (z * z).sum(axis=2)).T  # (T, K)
        alpha = self.log_start + frame[0]
        for t in range(1, len(frame)):
            m = alpha.max()
            alpha = m + np.log(np.exp(alpha - m) @ self.trans + 1e-300) + frame[t]
        m = alpha.max()
        return float(m + math.log(np.exp(alpha - m).sum()))


@dataclass(frozen=True)
class Decision:
    """What one window was: a gesture or ``none``, with its evidence."""

    label: str
    confidence: float
    log_likelihood: float
    """Per frame, of the best model."""
    margin: float
    """Per frame, best minus runner-up."""


class GestureRecognizer:
    """One continuous HMM per gesture, with likelihood rejection (module docstring)."""

    def __init__(self, *, max_states: int = 5, absolute_quantile: float = 0.02,
                 absolute_margin: float = 1.0, relative: float = 0.5, n_iter: int = 30,
                 rate_hz: float = RATE_HZ, window_s: float = WINDOW_S,
                 random_state: int = 0) -> None:
        self.max_states = max_states
        self.absolute_quantile = absolute_quantile
        self.absolute_margin = absolute_margin
        self.relative = relative
        self.n_iter = n_iter
        self.rate_hz = rate_hz
        self.window_s = window_s
        self.random_state = random_state

    @property
    def window_frames(self) -> int:
        return round(self.window_s * self.rate_hz) + 1

    def fit(self, windows: Sequence[np.ndarray], labels: Sequence[str],
            negatives: Sequence[np.ndarray] | Mapping[str, Sequence[np.ndarray]] = ()
            ) -> GestureRecognizer:
        """Train on observation sequences (``window_features`` of labelled spans or
        windows) labelled with a gesture, and ``negatives``: motion that is no gesture,
        unnamed or by kind (``{"glance": [...], ...}``).

        The negatives train the non-gesture (filler) models of HMM gesture spotting, one per
        kind: a window a filler explains best is ``none``, and the relative threshold is the
        margin over the runner-up, fillers included. The absolute threshold of each gesture
        is a low quantile of its own training windows' per-frame log-likelihood, less
        ``absolute_margin``.
        """
        import hmmlearn.hmm  # noqa: F401 - loaded before the limit, so that it applies
        import sklearn.mixture  # noqa: F401
        from threadpoolctl import threadpool_limits

        if len(windows) != len(labels):
            raise ValueError("one label per window")
        kinds = sorted(set(labels) - {NONE})
        if not kinds:
            raise ValueError("no gesture windows to learn from")
        self.classes_ = kinds
        self.models_: dict[str, object] = {}
        self.states_: dict[str, int] = {}
        groups = {k: [w for w, lab in zip(windows, labels, strict=True) if lab == k and len(w) > 1]
                  for k in kinds}
        named = negatives if isinstance(negatives, Mapping) else {"": negatives}
        for name, seqs in named.items():
            seqs = [w for w in seqs if len(w) > 1]
            if seqs:
                groups[f"{NONE}:{name}" if name else NONE] = seqs
        gesture_windows = [w for k in kinds for w in groups[k]]
        self.gate_ = 0.5 * np.quantile([_energy(w) for w in gesture_windows], 0.02, axis=0)
        with threadpool_limits(1):  # small matrices: threads only contend
            for kind, seqs in groups.items():
                self.models_[kind], self.states_[kind] = self._fit_one(seqs)
            self.absolute_: dict[str, float] = {}
            for kind in kinds:
                own = self._scores(groups[kind], kind)
                self.absolute_[kind] = (float(np.quantile(own, self.absolute_quantile))
                                        - self.absolute_margin)
        return self

    def _fit_one(self, seqs: list[np.ndarray]) -> tuple[object, int]:
        """BIC picks the number of states on Gaussian mixtures of the frames; the winning
        mixture's means and covariances start Baum-Welch."""
        from hmmlearn.hmm import GaussianHMM
        from sklearn.mixture import GaussianMixture

        data = np.vstack(seqs)
        best = None
        for k in range(1, self.max_states + 1):
            if len(data) < 10 * k:
                break
            gmm = GaussianMixture(k, covariance_type="full", reg_covar=1e-4,
                                  random_state=self.random_state).fit(data)
            bic = gmm.bic(data)
            if best is None or bic < best[0]:
                best = (bic, k, gmm)
        if best is None:
            raise ValueError("too few frames to learn a gesture from")
        _, k, gmm = best
        hmm = GaussianHMM(n_components=k, covariance_type="full", n_iter=self.n_iter,
                          init_params="st", params="stmc", min_covar=1e-4,
                          random_state=self.random_state)
        hmm.means_ = gmm.means_
        hmm.covars_ = gmm.covariances_ + 1e-4 * np.eye(data.shape[1])
        chatter = logging.getLogger("hmmlearn.base")
        level = chatter.level
        chatter.setLevel(logging.ERROR)  # "not converging" on the last digits of EM
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                hmm.fit(data, lengths=[len(s) for s in seqs])
        finally:
            chatter.setLevel(level)
        return hmm, k

    def _scores(self, windows: Sequence[np.ndarray], kind: str) -> np.ndarray:
        scorer = self._scorer(kind)
        return np.array([scorer.score(w) / len(w) for w in windows]) if windows else np.zeros(0)

    def _scorer(self, kind: str) -> ForwardScorer:
        scorers = self.__dict__.setdefault("scorers_", {})
        if kind not in scorers:
            scorers[kind] = ForwardScorer.of(self.models_[kind])
        return scorers[kind]

    def decide(self, window: np.ndarray) -> Decision:
        """The gesture one observation window is, or ``none`` (rejected)."""
        if len(window) == 0:
            return Decision(NONE, 0.0, -math.inf, 0.0)
        if not (_energy(window) >= self.gate_).any():  # still head, hanging arms
            return Decision(NONE, 1.0, -math.inf, math.inf)
        scores = {k: self._scorer(k).score(window) / len(window) for k in self.models_}
        ranked = sorted(scores.items(), key=lambda kv: -kv[1])
        best, ll = ranked[0]
        if best.startswith(NONE):
            return Decision(NONE, 1.0 - math.exp(-(ll - ranked[1][1])), ll, ll - ranked[1][1])
        second = ranked[1][1] if len(ranked) > 1 else -math.inf
        margin = ll - second
        accepted = ll >= self.absolute_[best] and margin >= self.relative
        confidence = 1.0 / (1.0 + math.exp(-(ll - self.absolute_[best])))
        confidence = min(confidence, 1.0 - math.exp(-max(margin, 0.0)))
        return Decision(best if accepted else NONE, confidence if accepted else 1 - confidence,
                        ll, margin)

    def predict(self, windows: Sequence[np.ndarray]) -> list[str]:
        return [self.decide(w).label for w in windows]


@dataclass(frozen=True)
class GestureEvent:
    """A gesture of one person from ``start_ns`` to ``end_ns`` (``none``: it ended)."""

    track_id: int
    label: str
    start_ns: int
    end_ns: int
    confidence: float
    log_likelihood: float
    frames: tuple[BodyFrame, ...] = ()
    """The body frames of the gesture's windows (pointing reads the arm from them)."""


def single_threaded_blas() -> None:
    """Let numpy's and scipy's BLAS use one thread from now on, process-wide: the models'
    matrices are 6 x 6, and on a shared machine BLAS threads spend 10 ms per product
    waiting for each other instead of 10 us computing."""
    import hmmlearn.hmm  # noqa: F401 - every BLAS the scorer uses is loaded before the limit
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


@dataclass
class GestureTracker:
    """One person's gestures as their body frames arrive (module docstring)."""

    recognizer: GestureRecognizer
    track_id: int = 0
    hop: int = 3
    """Frames (at the model's rate) between two windows."""
    agree: int = 2
    """Windows in a row that must agree to start (or, ``none``, to end) a gesture."""
    frames_: list[BodyFrame] = field(default_factory=list)
    current_: str = NONE
    since_ns_: int = 0
    streak_: list[Decision] = field(default_factory=list)
    last_window_ns_: int = 0
    gesture_frames_: list[BodyFrame] = field(default_factory=list)

    def __post_init__(self) -> None:
        single_threaded_blas()

    def reset(self) -> None:
        self.frames_.clear()
        self.streak_.clear()
        self.gesture_frames_.clear()
        self.current_, self.since_ns_, self.last_window_ns_ = NONE, 0, 0

    def interrupt(self, stamp_ns: int) -> GestureEvent:
        """The end of the current gesture now (the person walked off, was lost)."""
        return GestureEvent(self.track_id, NONE, self.since_ns_, stamp_ns, 1.0, -math.inf)

    def update(self, frame: BodyFrame) -> list[GestureEvent]:
        """Take one body frame (stamps increasing); returns gestures that started or ended."""
        if self.frames_ and frame.stamp_ns <= self.frames_[-1].stamp_ns:
            return []
        if self.frames_ and frame.stamp_ns - self.frames_[-1].stamp_ns > 1e9:
            self.frames_.clear()  # a gap: the body was lost, start over
        self.frames_.append(frame)
        rec = self.recognizer
        span_ns = rec.window_s * 1e9
        while self.frames_ and frame.stamp_ns - self.frames_[0].stamp_ns > span_ns + 0.3e9:
            self.frames_.pop(0)
        if frame.stamp_ns - self.frames_[0].stamp_ns < span_ns:
            return []
        if frame.stamp_ns - self.last_window_ns_ < self.hop / rec.rate_hz * 1e9 - 1e6:
            return []
        self.last_window_ns_ = frame.stamp_ns
        window = [f for f in self.frames_ if frame.stamp_ns - f.stamp_ns <= span_ns + 1e6]
        raw = resample(window, rec.rate_hz)
        decision = rec.decide(window_features(raw, rec.rate_hz))
        return self._vote(decision, window)

    def _vote(self, decision: Decision, window: list[BodyFrame]) -> list[GestureEvent]:
        start_ns, end_ns = window[0].stamp_ns, window[-1].stamp_ns
        if self.streak_ and self.streak_[-1].label != decision.label:
            self.streak_.clear()
        self.streak_.append(decision)
        if self.current_ != NONE and decision.label == self.current_:
            self.gesture_frames_.extend(f for f in window if f.stamp_ns >
                                        (self.gesture_frames_[-1].stamp_ns
                                         if self.gesture_frames_ else 0))
        if len(self.streak_) < self.agree or decision.label == self.current_:
            return []
        events = []
        if self.current_ != NONE:
            events.append(GestureEvent(self.track_id, NONE, self.since_ns_, end_ns, 1.0,
                                       decision.log_likelihood))
        self.current_ = decision.label
        if decision.label != NONE:
            self.since_ns_ = start_ns
            self.gesture_frames_ = list(window)
            confidence = float(np.mean([d.confidence for d in self.streak_]))
            events.append(GestureEvent(self.track_id, decision.label, start_ns, end_ns,
                                       confidence, decision.log_likelihood,
                                       tuple(window)))
        return events
