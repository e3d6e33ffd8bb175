"""Linear heads of the improved predictor: one-vs-rest linear SVMs on encoded feature groups,
with softmax confidences calibrated on held-out trials.

Scale: every liblinear fit of a head (the inner folds x C grid and the final fit) is
independent, so they run concurrently on ``n_jobs`` threads (liblinear releases the GIL;
X is shared, not copied). The speech head, with hundreds of classes, calibrates its
temperature on one held-out split of the trials (``calibration="holdout"``) instead of
``inner_folds`` out-of-fold fits: the temperature is one number, and one held-out fold
estimates it as well as three, at a third of the cost.
"""

from __future__ import annotations

import warnings
from collections.abc import Hashable, Mapping, Sequence
from typing import Any, Literal

import numpy as np
from scipy import sparse

from netrobot.learning.encoding import TermEncoder
from netrobot.learning.features import Features
from netrobot.learning.labels import decode_labels, encode_labels
from netrobot.learning.model_store import check_kind, prefixed, unprefixed

SPATIAL_C_GRID = (0.1, 0.25, 0.5, 1.0)
"""Regularisation grid of :class:`LinearHead`, searched by inner grouped CV."""


SPEECH_C = 0.5
"""Regularisation of the speech head (fixed: the inner search would cost a fit per C on
hundreds of classes; 0.5 is the spatial head's usual choice on the real data)."""
SPEECH_C_GRID = (SPEECH_C,)


def softmax(z: np.ndarray) -> np.ndarray:
    e = np.exp(z - z.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)


class LinearHead:
    """A linear SVM (one-vs-rest, squared hinge, L2; liblinear) on :class:`TermEncoder`
    vectors of the feature groups, with a softmax confidence: the improved predictor's
    spatial target and speech element (see :class:`ShopkeeperPredictor`).

    **No tuning on test data**: with ``C="cv"`` the regularisation is chosen from
    :data:`SPATIAL_C_GRID` by grouped (by trial) ``inner_folds``-fold CV *inside the rows
    given to fit* (the encoder refitted per inner fold; ties: the smaller C). The
    confidence is ``softmax(decision / T)`` with the temperature T fitted (max likelihood)
    on the same inner out-of-fold decision values, so it is calibrated on held-out trials.
    Prediction is numpy only (``coef``/``intercept``); the sklearn estimator is not kept.
    """

    def __init__(
        self,
        groups: Sequence[str],
        *,
        C: float | Literal["cv"] = "cv",
        grid: Sequence[float] = SPATIAL_C_GRID,
        inner_folds: int = 3,
        random_state: int = 0,
        calibration: Literal["cv", "holdout"] = "cv",
        n_jobs: int | None = -1,
    ) -> None:
        self.groups = tuple(groups)
        self.C = C
        self.grid = tuple(grid)
        self.inner_folds = inner_folds
        self.random_state = random_state
        self.calibration = calibration
        self.n_jobs = n_jobs

    def _fit_linear(
        self, X: sparse.csr_matrix, y: np.ndarray, n_classes: int, C: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """(coef (n_classes, d), intercept (n_classes,)); classes absent from y score -inf."""
        from sklearn.svm import LinearSVC

        present = np.unique(y)
        coef = np.zeros((n_classes, X.shape[1]))
        intercept = np.full(n_classes, -np.inf)
        if present.size == 1:
            intercept[present[0]] = 0.0
            return coef, intercept
        with warnings.catch_warnings():  # many singleton speech classes are expected here
            warnings.filterwarnings("ignore", message="The number of unique classes")
            svc = LinearSVC(C=C, random_state=self.random_state, max_iter=5000).fit(X, y)
        w, b = svc.coef_, svc.intercept_
        if present.size == 2:  # one decision d for classes_[1]; as two scores (-d/2, d/2)
            w, b = np.vstack([-w / 2, w / 2]), np.array([-b[0] / 2, b[0] / 2])
        coef[svc.classes_] = w
        intercept[svc.classes_] = b
        return coef, intercept

    def fit(
        self, feats: Sequence[Features], targets: Sequence[Hashable], trial_ids: Sequence[str]
    ) -> LinearHead:
        from joblib import Parallel, delayed

        self.classes_ = sorted(set(targets))  # type: ignore[type-var]
        index = {c: k for k, c in enumerate(self.classes_)}
        y = np.array([index[t] for t in targets])
        k = len(self.classes_)
        grid = self.grid if self.C == "cv" else (float(self.C),)
        self.encoder_ = TermEncoder(self.groups).fit(feats)
        X = self.encoder_.transform(feats)
        splits = self._splits(feats, y, trial_ids)
        inner = []  # (split, C, Xte rows) per held-out fit
        jobs = []
        for tr, te in splits:
            enc = TermEncoder(self.groups).fit([feats[i] for i in tr])
            Xtr, Xte = enc.transform([feats[i] for i in tr]), enc.transform([feats[i] for i in te])
            for C in grid:
                inner.append((te, C, Xte))
                jobs.append(delayed(self._fit_linear)(Xtr, y[tr], k, C))
        final_C = grid[0] if len(grid) == 1 else None
        if final_C is not None:  # the final fit needs no inner result: run it alongside
            jobs.append(delayed(self._fit_linear)(X, y, k, float(final_C)))
        fitted = Parallel(n_jobs=self.n_jobs, prefer="threads")(jobs) if jobs else []
        if not splits:
            self.C_, self.temperature_ = grid[0] if len(grid) else 1.0, 1.0
        else:
            out = {C: np.full((len(y), k), np.nan) for C in grid}
            held = np.zeros(len(y), dtype=bool)
            for (te, C, Xte), (coef, b) in zip(inner, fitted, strict=False):
                out[C][te] = np.asarray(Xte @ coef.T) + b
                held[te] = True
            accs = [float((out[C][held].argmax(axis=1) == y[held]).mean()) for C in grid]
            best = int(np.argmax(accs))  # first maximum: the smallest C among ties
            self.C_, self.cv_accuracy_ = grid[best], accs[best]
            self.temperature_ = _fit_temperature(out[self.C_][held], y[held])
        if final_C is not None:
            self.coef_, self.intercept_ = fitted[-1]
        else:
            self.coef_, self.intercept_ = self._fit_linear(X, y, k, float(self.C_))
        return self

    def _splits(
        self, feats: Sequence[Features], y: np.ndarray, trial_ids: Sequence[str]
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Grouped (by trial) inner splits: ``inner_folds`` of them, or the first one alone
        with ``calibration="holdout"``; none when there are too few trials or classes."""
        from sklearn.model_selection import GroupKFold

        del feats
        folds = min(self.inner_folds, len(set(trial_ids)))
        if folds < 2 or len(set(y.tolist())) < 2:
            return []
        splits = list(GroupKFold(n_splits=folds).split(y, groups=list(trial_ids)))
        return splits[:1] if self.calibration == "holdout" else splits

    def decision_function(self, feats: Sequence[Features]) -> np.ndarray:
        """Row by row, gathering the coefficients of each row's non-zero columns: no sparse
        matrix per online call, and a row's scores are the same bits alone or in a batch."""
        out = np.tile(self.intercept_, (len(feats), 1))
        for i, f in enumerate(feats):
            cols, vals = self.encoder_.encode(f)
            if cols.size:
                out[i] += self.coef_[:, cols] @ vals
        return out

    def predict_proba(self, feats: Sequence[Features]) -> np.ndarray:
        return softmax(self.decision_function(feats) / self.temperature_)

    def to_config(self) -> dict[str, Any]:
        return {"kind": "LinearHead", "groups": list(self.groups),
                "C": self.C, "grid": list(self.grid), "inner_folds": self.inner_folds,
                "random_state": self.random_state, "calibration": self.calibration,
                "C_": float(self.C_),
                "temperature_": float(self.temperature_),
                "classes": encode_labels(self.classes_), "encoder": self.encoder_.to_config()}

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"coef": self.coef_.copy(), "intercept": self.intercept_.copy(),
                **prefixed("encoder.", self.encoder_.to_arrays())}

    @classmethod
    def from_arrays(
        cls, config: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
    ) -> LinearHead:
        if config.get("kind") == "LinearSpatialHead":  # its name in models saved before
            config = {**config, "kind": "LinearHead"}
        check_kind(config, "LinearHead")
        self = cls(config["groups"], C=config["C"], grid=config["grid"],
                   inner_folds=int(config["inner_folds"]),
                   random_state=int(config["random_state"]),
                   calibration=config.get("calibration", "cv"))
        self.C_, self.temperature_ = float(config["C_"]), float(config["temperature_"])
        self.classes_ = decode_labels(config["classes"])
        self.encoder_ = TermEncoder.from_arrays(config["encoder"], unprefixed("encoder.", arrays))
        self.coef_ = np.asarray(arrays["coef"], dtype=np.float64)
        self.intercept_ = np.asarray(arrays["intercept"], dtype=np.float64)
        if self.coef_.shape != (len(self.classes_), self.encoder_.n_features_):
            raise ValueError(f"coef {self.coef_.shape} does not fit {len(self.classes_)} classes "
                             f"x {self.encoder_.n_features_} features")
        return self


def _fit_temperature(decision: np.ndarray, y: np.ndarray) -> float:
    """The T minimising the log loss of softmax(decision / T) (rows whose true class had no
    training example in their inner fold are left out)."""
    from scipy.optimize import minimize_scalar

    ok = np.isfinite(decision[np.arange(len(y)), y])
    if not ok.any():
        return 1.0
    d, t = decision[ok], y[ok]

    def nll(log_t: float) -> float:
        z = d / np.exp(log_t)
        z = z - z.max(axis=1, keepdims=True)
        return float(-(z[np.arange(len(t)), t] - np.log(np.exp(z).sum(axis=1))).mean())

    res = minimize_scalar(nll, bounds=(np.log(1e-3), np.log(1e3)), method="bounded")
    return float(np.exp(res.x))
