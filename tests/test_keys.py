import pytest

from netrobot import keys
from netrobot.errors import KeyExprError
from netrobot.messages import SAMPLE_TYPES


def test_key_round_trip():
    k = keys.key("perception", "track", 17, site="shop1")
    assert k == "netrobot/shop1/perception/track/17"
    parsed = keys.parse(k)
    assert (parsed.site, parsed.domain, parsed.kind, parsed.entity) == (
        "shop1",
        "perception",
        "track",
        "17",
    )
    assert parsed.schema_name == "netrobot.PersonTrack"


def test_every_kind_names_a_sample_type():
    assert set(keys.KINDS.values()) == set(SAMPLE_TYPES)


@pytest.mark.parametrize(
    "bad",
    [
        ("perception", "nope", 1),
        ("perception", "track", "a/b"),
        ("perception", "track", "*"),
        ("perception", "track", ""),
        ("perception", "track", "7\n"),
        ("perception", "track", "x" * 129),
    ],
)
def test_bad_keys_are_refused_with_a_reason(bad):
    with pytest.raises(KeyExprError, match=r"unknown key kind|entity id"):
        keys.key(*bad)


def test_parse_rejects_foreign_keys():
    with pytest.raises(KeyExprError, match="not a netrobot key"):
        keys.parse("ros/topic")
    assert keys.schema_for_key("ros/topic") is None


def test_liveliness_key():
    assert (
        keys.liveliness_key("recorder", "recorder-1", site="s")
        == "netrobot/s/system/alive/recorder/recorder-1"
    )


def test_sample_schema_is_the_key_tables_and_refuses_malformed_netrobot_keys():
    assert keys.sample_schema("netrobot/s/perception/track/7") == "netrobot.PersonTrack"
    assert keys.sample_schema("ros/topic") is None
    for bad in ("netrobot/s/perception/track/7\n", "netrobot/s/nope/track/7",
                "netrobot/s/perception/track", "netrobot/s\n/perception/track/7"):
        with pytest.raises(KeyExprError):
            keys.sample_schema(bad)
