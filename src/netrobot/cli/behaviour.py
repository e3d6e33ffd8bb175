"""segments, formations, clusters, behave, announce: the learned shopkeeper on the bus."""

from __future__ import annotations

import re
import time
from pathlib import Path

import click

from netrobot import keys
from netrobot.bus.session import SessionSettings, open_session
from netrobot.cli.options import service_options, session_options, stop_event
from netrobot.errors import ConfigError
from netrobot.shop.site import Site


def _model_option(required: bool):
    return click.option(
        "--model", "model_dir", required=required,
        type=click.Path(exists=True, file_okay=False, path_type=Path),
        help="Trained model directory (models/NAME); a newer one announced on "
             "learning/model/* replaces it without a restart.")


tracks_option = click.option(
    "--tracks", "track_kind", type=click.Choice(keys.TRACK_SOURCES), default="perception",
    show_default=True,
    help="Track source: the tracker, or the simulator's ground truth (for sim replays).")


def _load(model_dir: Path | None):
    if model_dir is None:
        return None
    from netrobot.learning.model import ShopkeeperModel

    return ShopkeeperModel.load(model_dir)


def _run(service) -> None:
    stop = stop_event()
    with service:
        stop.wait()


@click.command()
@_model_option(required=False)
@tracks_option
@service_options()
@session_options()
def segments(model_dir: Path | None, track_kind: str, settings: SessionSettings,
             service: dict) -> None:
    """Tracks in, walking/stopped segments (behaviour/segment/<track>) out."""
    from netrobot.learning.services import SegmentationService

    model = _load(model_dir)
    with open_session(settings) as session:
        _run(SegmentationService(session, model, track_kind=track_kind, site=settings.site,
                                 **service))


@click.command()
@_model_option(required=False)
@tracks_option
@service_options()
@session_options(site_description=True)
def formations(model_dir: Path | None, track_kind: str, site: Site,
               settings: SessionSettings, service: dict) -> None:
    """Tracks in, customer-shopkeeper formation changes (behaviour/formation/shop) out.

    The site's products define PRESENT_X."""
    from netrobot.learning.services import FormationService

    model = _load(model_dir)
    with open_session(settings) as session:
        _run(FormationService(session, model, track_kind=track_kind, site=site, **service))


@click.command()
@_model_option(required=True)
@service_options()
@session_options()
def clusters(model_dir: Path, settings: SessionSettings, service: dict) -> None:
    """Shopkeeper utterances in, speech-cluster assignments (speech/cluster/<device>) out."""
    from netrobot.learning.services import UtteranceClusterService

    model = _load(model_dir)
    with open_session(settings) as session:
        _run(UtteranceClusterService(session, model, site=settings.site, **service))


@click.command()
@_model_option(required=True)
@tracks_option
@click.option("--robot-id", default="robot-1", show_default=True,
              help="Robot whose actions are published (behaviour/action/<robot-id>).")
@service_options()
@session_options(site_description=True, site_source=True)
def behave(model_dir: Path, track_kind: str, robot_id: str, site: Site, site_source: str,
           settings: SessionSettings, service: dict) -> None:
    """Tracks, speaker associations and utterances in; for every customer action, the
    customer action (behaviour/customer_action/<track>) and the model's robot action
    (behaviour/action/<robot>) out. The site's products define PRESENT_X; the robot states
    product facts from the site file's current product table (an edited file is read
    again, no restart)."""
    from netrobot.learning.services import BehaviourService

    model = _load(model_dir)
    with open_session(settings) as session:
        _run(BehaviourService(session, model, robot_id=robot_id, track_kind=track_kind,
                              site=site, site_source=site_source, **service))


def announcement_of(model_dir: Path, uri: str | None = None):
    """The :class:`~netrobot.messages.ModelAnnouncement` of a saved model directory."""
    from netrobot.learning.model_store import load_model
    from netrobot.messages import ModelAnnouncement

    manifest = load_model(model_dir).manifest
    metrics = {k: float(v) for k, v in (manifest.get("metrics") or {}).items()
               if isinstance(v, int | float) and not isinstance(v, bool)}
    return ModelAnnouncement(
        stamp_ns=0, frame_id="world", source="announce", seq=0,
        model_name=str(manifest.get("name") or model_dir.name),
        version=str(manifest.get("version", "")),
        created_ns=int(manifest.get("created_ns", 0)),
        uri=uri or str(model_dir.resolve()),
        trained_on=[str(i.get("path")) for i in manifest.get("inputs", [])],
        metrics=metrics)


@click.command()
@click.argument("model_dir", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--uri", default=None,
              help="Where services load the model from (default: the directory's absolute "
                   "path, for services on this machine).")
@click.option("--wait", default=2.0, show_default=True,
              help="Seconds to wait for a listening service before announcing anyway.")
@session_options()
def announce(model_dir: Path, uri: str | None, wait: float, settings: SessionSettings) -> None:
    """Announce a trained model (learning/model/<name>): running services swap to it."""
    from netrobot.bus.pubsub import SamplePublisher
    from netrobot.messages import ModelAnnouncement

    sample = announcement_of(model_dir, uri)
    entity = re.sub(r"[^A-Za-z0-9_.\-]", "_", sample.model_name) or "model"
    with open_session(settings) as session:
        pub = SamplePublisher(session, keys.key("learning", "model", entity, site=settings.site),
                              ModelAnnouncement.schema_name, source="announce")
        if not pub.wait_for_subscribers(wait):
            click.echo("no service is listening for models; announcing anyway", err=True)
        sent = pub.put(sample)
        time.sleep(0.2)  # let the sample leave before the session closes
    if not sent.version:
        raise ConfigError(f"{model_dir}: model manifest has no version")
    click.echo(f"announced {sent.model_name} version {sent.version} ({sent.uri})")


COMMANDS = [segments, formations, clusters, behave, announce]
