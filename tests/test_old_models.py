"""Models saved before the site description existed (their config names a scenario, their
labels were the predictor's ``RobotAction``) still load and predict exactly what they did.

``tests/data/model-before-site`` was written by the code of that time: a model trained on 24
simulated interactions, the rows it was trained on, and its online predictions for them."""

from pathlib import Path

import msgspec

from netrobot.learning.labels import ResponseLabel
from netrobot.learning.model import Prediction, ShopkeeperModel
from netrobot.learning.rows import read_interactions_csv

DATA = Path(__file__).parent / "data" / "model-before-site"


def test_a_model_saved_before_sites_loads_and_predicts_the_same():
    model = ShopkeeperModel.load(DATA / "model")
    assert model.site == "camera-shop"  # the scenario name it was saved with
    assert all(isinstance(c, ResponseLabel) for c in model.predictor_.classes_)
    rows = read_interactions_csv(DATA / "rows.csv")
    before = msgspec.json.decode((DATA / "predictions.json").read_bytes(), type=list[Prediction])
    assert len(rows) == len(before) > 100
    assert model.predict_trial(rows, online=True) == before
    assert model.predict_trial(rows) == before  # the batch path too
