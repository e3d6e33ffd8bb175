"""Pictures of what was learned, for checking by eye (matplotlib, Agg canvas, no display).

The drawing itself lives in :mod:`netrobot.shop.plot` (floor plan, stop scatter); this module
only feeds it a fitted model, so simulated and learned plots look the same.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from netrobot.learning.stops import StopLocations
from netrobot.shop.plot import plot_stop_locations
from netrobot.shop.site import Site


def plot_stop_clusters(
    model: StopLocations,
    site: Site,
    stops_by_role: Mapping[str, np.ndarray],
    path: str | Path,
) -> Path:
    """The paper's Figure 2 for every role: stop positions coloured by the cluster the model
    puts them in, cluster centres as big X with their location names, over the shop's floor
    plan; writes a PNG and returns its path."""
    xy = {r: np.asarray(v, dtype=float).reshape(-1, 2) for r, v in stops_by_role.items()}
    labels = {r: model.predict(r, v) for r, v in xy.items() if r in model.centres_ and len(v)}
    return plot_stop_locations(
        site,
        xy,
        labels,
        {r: model.centres_[r] for r in model.roles},
        {r: model.names_[r] for r in model.roles},
        path,
    )
