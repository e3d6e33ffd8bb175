"""The phone recogniser error model reproduces the reference paper's 53 / 30 / 17 % outcomes."""

from __future__ import annotations

import numpy as np
import pytest

from netrobot.errors import ConfigError
from netrobot.sim.asr import (
    AsrErrorModel,
    Recognition,
    dialogue_vocabulary,
    outcome_shares,
    phonetic_key,
    word_error_rate,
)
from netrobot.sim.scenario import Asr, load_scenario

N = 3000


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("camera-shop")


@pytest.fixture(scope="module")
def vocabulary(scenario):
    return dialogue_vocabulary(scenario)


@pytest.fixture(scope="module")
def utterances(scenario):
    d = scenario.dialogue
    return [*(p for i in d.intents for p in i.paraphrases), *d.customer_accepts,
            *d.customer_declines, *d.customer_calls, *d.customer_farewells]


def _run(config: Asr, vocabulary, utterances, seed: int = 1) -> list[Recognition]:
    model = AsrErrorModel(config, vocabulary)
    rng = np.random.default_rng(seed)
    return [model.recognise(utterances[i], rng) for i in rng.integers(len(utterances), size=N)]


@pytest.fixture(scope="module")
def default_run(scenario, vocabulary, utterances):
    return _run(scenario.asr, vocabulary, utterances)


def _by(recognitions, outcome):
    return [r for r in recognitions if r.outcome == outcome]


def test_vocabulary_covers_dialogue_and_filled_answers(vocabulary):
    lower = {w.lower() for w in vocabulary}
    assert {"shoot", "video", "heavy", "lens", "interchangeable"} <= lower  # paraphrases
    assert {"zeiss", "leica", "lumix", "grams", "sony"} <= lower  # answers filled per product
    assert not any("{" in w for w in vocabulary)
    assert len(lower) == len(vocabulary)


@pytest.mark.parametrize("config", [Asr(), Asr(correct=0.8, minor=0.15, nonsense=0.05)])
def test_outcome_shares_match_config(config, vocabulary, utterances):
    shares = outcome_shares(_run(config, vocabulary, utterances))
    for outcome in ("correct", "minor", "nonsense"):
        assert shares[outcome] == pytest.approx(getattr(config, outcome), abs=0.03)


def test_correct_is_the_truth(default_run):
    assert all(r.text == r.true_text for r in _by(default_run, "correct"))


def test_minor_errors_differ_but_keep_most_words(default_run):
    minor = _by(default_run, "minor")
    assert all(r.text.lower() != r.true_text.lower() for r in minor)
    wer = np.mean([word_error_rate(r.true_text, r.text) for r in minor])
    assert 0.1 < wer < 0.5


def test_nonsense_is_mostly_unrelated(default_run):
    wer = np.mean([word_error_rate(r.true_text, r.text) for r in _by(default_run, "nonsense")])
    assert wer > 0.7


def test_confidence_correlates_with_correctness(default_run):
    conf = {o: np.mean([r.confidence for r in _by(default_run, o)])
            for o in ("correct", "minor", "nonsense")}
    assert conf["correct"] > conf["minor"] > conf["nonsense"]
    c = np.array([r.confidence for r in default_run])
    assert ((c >= 0) & (c <= 1)).all()
    correct = np.array([r.outcome == "correct" for r in default_run], dtype=float)
    assert np.corrcoef(c, correct)[0, 1] > 0.4


def test_alternatives_are_a_short_n_best(default_run):
    assert all(len(r.alternatives) <= 3 and r.text not in r.alternatives for r in default_run)
    minor = _by(default_run, "minor")
    assert any(r.true_text in r.alternatives for r in minor)


def test_deterministic_for_a_seed(scenario, vocabulary, utterances):
    a = _run(scenario.asr, vocabulary, utterances[:20], seed=5)[:200]
    b = _run(scenario.asr, vocabulary, utterances[:20], seed=5)[:200]
    c = _run(scenario.asr, vocabulary, utterances[:20], seed=6)[:200]
    assert a == b
    assert a != c


def test_paper_example_shoot_heard_as_should(scenario, vocabulary):
    model = AsrErrorModel(scenario.asr, vocabulary)
    rng = np.random.default_rng(3)
    minor = [r.text for r in (model.recognise("can it shoot video", rng) for _ in range(600))
             if r.outcome == "minor"]
    assert "can it should video" in minor
    assert sum("should" in t.split() for t in minor) >= 5


def test_phonetic_confusions_come_from_vocabulary(scenario, vocabulary):
    model = AsrErrorModel(scenario.asr, vocabulary)
    assert {"should", "Chevy", "room", "lands"} <= {
        *model.confusions("shoot"), *model.confusions("heavy"),
        *model.confusions("zoom"), *model.confusions("lens")}
    # Beyond the table: vocabulary words that sound alike by the key.
    assert "better" in model.confusions("battery")
    assert phonetic_key("zoom") == "sm" and phonetic_key("room") == "rm"


def test_word_error_rate():
    assert word_error_rate("can it shoot video", "can it shoot video") == 0
    assert word_error_rate("can it shoot video", "Can it should video") == 0.25
    assert word_error_rate("is it heavy", "") == 1
    assert word_error_rate("", "") == 0


def test_empty_text_and_bad_config(scenario, vocabulary):
    model = AsrErrorModel(scenario.asr, vocabulary)
    r = model.recognise("", np.random.default_rng(0))
    assert (r.text, r.outcome) == ("", "correct")
    with pytest.raises(ConfigError):
        AsrErrorModel(Asr(correct=-0.1, minor=0.6, nonsense=0.5), vocabulary)
    assert outcome_shares([]) == {"correct": 0.0, "minor": 0.0, "nonsense": 0.0}
