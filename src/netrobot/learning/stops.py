"""Typical stopping locations: k-means over stopped segments, per role (paper, Sec. III.A).

Raw positions are too fine-grained to learn from, so every stop of a role is clustered and
each cluster is named after the known object it belongs to (door, service counter, a
product), as in the paper's Figure 2. A person's location is then the name of the nearest
cluster centre of their role; a walk is a transition between two such names.

Choices:

* ``k`` is the one with the best silhouette score over ``k_range`` unless ``n_clusters``
  fixes it (an int for every role, or a ``{role: k}`` dict): the number of places is a
  property of the shop, but one does not want to count them by hand for every new shop.
* Names are unique within a role. Centres and objects are matched one-to-one by least total
  distance (Hungarian assignment), so a cluster takes the object it is closest to unless a
  closer cluster needs it (the shopkeeper's spot beside the Canon display is nearer the
  counter than the Canon viewpoint, yet is the Canon place); distances are weighted by the
  number of stops, so the busier of two clusters near one object gets its plain name. Pairs
  farther apart than ``max_name_m`` are not matched. A cluster left over takes its nearest
  object's name with a suffix (``SONY_2``) when that object is within ``max_name_m``, else
  ``MIDDLE`` (``MIDDLE_2`` ...): a real spot, just not at any known object.
* The model is a list of centres and names per role: :meth:`to_config` is plain JSON and
  :meth:`label` is a nearest-centre lookup, so no pickled estimator is ever loaded.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment
from sklearn.cluster import KMeans
from sklearn.metrics import silhouette_score

from netrobot.learning.rows import NONE

MIDDLE = "MIDDLE"
CONFIG_VERSION = 1


def name_clusters(
    centres: np.ndarray,
    objects: Mapping[str, tuple[float, float]],
    max_name_m: float,
    sizes: Sequence[int] | None = None,
) -> list[str]:
    """Unique names for cluster centres (see the module docstring for the rule).

    ``sizes`` (stops per cluster) weight the matching: leaving a cluster unmatched costs
    ``size * max_name_m`` and matching it ``size * distance``, so of two clusters near one
    object the busier one gets the plain name, the rarer one the suffix.
    """
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    k = len(centres)
    names: list[str | None] = [None] * k
    obj_names = list(objects)
    weight = np.ones(k) if sizes is None else np.asarray(sizes, dtype=float).reshape(k)
    if obj_names and k:
        pos = np.array([objects[n] for n in obj_names], dtype=float)
        dist = np.linalg.norm(centres[:, None, :] - pos[None, :, :], axis=2)
        match = np.where(dist <= max_name_m, weight[:, None] * dist, 1e12)
        unmatched = np.tile((weight * max_name_m)[:, None], (1, k))  # one dummy per cluster
        rows, cols = linear_sum_assignment(np.hstack([match, unmatched]))
        for r, c in zip(rows, cols, strict=True):
            if c < len(obj_names) and dist[r, c] <= max_name_m:
                names[r] = obj_names[c]
    else:
        dist = np.full((len(centres), 0), math.inf)
    taken = {n for n in names if n is not None}
    # leftovers, the closest to an object first, so suffixes follow distance
    left = [i for i, n in enumerate(names) if n is None]
    left.sort(key=lambda i: float(dist[i].min()) if dist.shape[1] else math.inf)
    for i in left:
        base = MIDDLE
        if dist.shape[1] and dist[i].min() <= max_name_m:
            base = obj_names[int(dist[i].argmin())]
        name, n = base, 1
        while name in taken:
            n += 1
            name = f"{base}_{n}"
        names[i] = name
        taken.add(name)
    return [str(n) for n in names]


class StopLocations:
    """Per-role k-means stop locations with names; fit on ``{role: (n, 2) stop positions}``.

    After :meth:`fit`: ``centres_[role]`` (k, 2), ``names_[role]`` (k names), ``k_[role]``
    and ``silhouette_[role]`` (None when k was fixed or too few stops to score).
    """

    def __init__(
        self,
        objects: Mapping[str, tuple[float, float]] | None = None,
        *,
        n_clusters: int | Mapping[str, int] | None = None,
        k_range: tuple[int, int] = (2, 10),
        max_name_m: float = 1.2,
        random_state: int = 0,
    ) -> None:
        self.objects = {str(k): (float(v[0]), float(v[1])) for k, v in (objects or {}).items()}
        self.n_clusters = n_clusters
        self.k_range = k_range
        self.max_name_m = max_name_m
        self.random_state = random_state
        self.centres_: dict[str, np.ndarray] = {}
        self.names_: dict[str, list[str]] = {}
        self.k_: dict[str, int] = {}
        self.silhouette_: dict[str, float | None] = {}

    # -- fitting -----------------------------------------------------------------------------
    def _fixed_k(self, role: str) -> int | None:
        if self.n_clusters is None:
            return None
        if isinstance(self.n_clusters, Mapping):
            return self.n_clusters.get(role)
        return int(self.n_clusters)

    def _kmeans(self, xy: np.ndarray, k: int) -> KMeans:
        return KMeans(n_clusters=k, n_init=4, random_state=self.random_state).fit(xy)

    def fit(self, stops_by_role: Mapping[str, np.ndarray | Sequence[Sequence[float]]]):
        """Cluster each role's stop positions; returns self."""
        for role, raw in stops_by_role.items():
            xy = np.asarray(raw, dtype=float).reshape(-1, 2)
            if len(xy) == 0:
                continue
            distinct = len(np.unique(np.round(xy, 6), axis=0))
            fixed = self._fixed_k(role)
            score: float | None = None
            if fixed is not None:
                k = max(1, min(fixed, distinct))
                km = self._kmeans(xy, k)
            elif distinct < 3:
                k = distinct
                km = self._kmeans(xy, k)
            else:
                lo, hi = self.k_range
                best: tuple[float, int, KMeans] | None = None
                for k in range(max(2, lo), min(hi, distinct - 1) + 1):
                    km = self._kmeans(xy, k)
                    s = float(silhouette_score(xy, km.labels_))
                    if best is None or s > best[0] + 1e-9:
                        best = (s, k, km)
                if best is None:  # the range allows no k for this few stops
                    k, km = 1, self._kmeans(xy, 1)
                else:
                    score, k, km = best
            centres = np.asarray(km.cluster_centers_, dtype=float)
            self.centres_[role] = centres
            sizes = np.bincount(km.labels_, minlength=len(centres))
            self.names_[role] = name_clusters(centres, self.objects, self.max_name_m, sizes)
            self.k_[role] = k
            self.silhouette_[role] = score
        return self

    # -- use ---------------------------------------------------------------------------------
    @property
    def roles(self) -> list[str]:
        return list(self.centres_)

    def predict(self, role: str, xy: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
        """Index of the nearest centre of ``role`` for each position (shape (n, 2))."""
        centres = self.centres_[role]
        points = np.asarray(xy, dtype=float).reshape(-1, 2)
        d = np.linalg.norm(points[:, None, :] - centres[None, :, :], axis=2)
        return d.argmin(axis=1)

    def label(self, x: float, y: float, role: str = "customer") -> str:
        """Name of the stop location of ``role`` nearest ``(x, y)`` (NONE for an unknown
        role, e.g. one never seen stopping)."""
        if role not in self.centres_:
            return NONE
        return self.names_[role][int(self.predict(role, [[x, y]])[0])]

    def labels(self, role: str, xy: np.ndarray | Sequence[Sequence[float]]) -> list[str]:
        names = self.names_[role]
        return [names[i] for i in self.predict(role, xy)]

    def centres_by_name(self, role: str = "shopkeeper") -> dict[str, tuple[float, float]]:
        """``{name: (x, y)}`` of a role's stop locations (the robot's named places); empty
        for a role never seen stopping."""
        if role not in self.centres_:
            return {}
        return {name: (float(x), float(y)) for name, (x, y)
                in zip(self.names_[role], self.centres_[role].tolist(), strict=True)}

    # -- persistence -------------------------------------------------------------------------
    def to_config(self) -> dict[str, Any]:
        """Plain JSON-able model: parameters, objects and per-role centres and names."""
        return {
            "version": CONFIG_VERSION,
            "objects": {k: list(v) for k, v in self.objects.items()},
            "params": {
                "n_clusters": (dict(self.n_clusters) if isinstance(self.n_clusters, Mapping)
                               else self.n_clusters),
                "k_range": list(self.k_range),
                "max_name_m": self.max_name_m,
                "random_state": self.random_state,
            },
            "roles": {
                role: {
                    "centres": self.centres_[role].round(6).tolist(),
                    "names": list(self.names_[role]),
                    "silhouette": self.silhouette_.get(role),
                }
                for role in self.centres_
            },
        }

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> StopLocations:
        if config.get("version") != CONFIG_VERSION:
            raise ValueError(f"stop locations config version {config.get('version')!r}, "
                             f"expected {CONFIG_VERSION}")
        params = dict(config.get("params", {}))
        params["k_range"] = tuple(params.get("k_range", (2, 10)))
        model = cls({k: tuple(v) for k, v in config.get("objects", {}).items()}, **params)
        for role, entry in config.get("roles", {}).items():
            centres = np.asarray(entry["centres"], dtype=float).reshape(-1, 2)
            names = [str(n) for n in entry["names"]]
            if len(names) != len(centres):
                raise ValueError(f"{role}: {len(names)} names for {len(centres)} centres")
            model.centres_[role] = centres
            model.names_[role] = names
            model.k_[role] = len(centres)
            model.silhouette_[role] = entry.get("silhouette")
        return model
