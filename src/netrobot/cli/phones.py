"""phones: the phones' ingestion server (docs/phones.md) on the bus."""

from __future__ import annotations

from pathlib import Path

import click

from netrobot.bus.session import SessionSettings, open_session
from netrobot.cli.options import service_options, session_options, stop_event

_file = click.Path(exists=True, dir_okay=False, path_type=Path)


@click.command()
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to listen on; 0.0.0.0 for phones on the shop's network.")
@click.option("--port", type=int, default=8080, show_default=True,
              help="TCP port (0: any free port).")
@click.option("--enrol-code", default=None, envvar="NETROBOT_ENROL_CODE",
              help="Code a phone needs to register (default: a fresh one, printed).")
@click.option("--admin-token", default=None, envvar="NETROBOT_ADMIN_TOKEN",
              help="Bearer token of POST /api/assign (default: assignments disabled).")
@click.option("--tls-cert", type=_file, help="PEM certificate: serve HTTPS/WSS.")
@click.option("--tls-key", type=_file, help="PEM private key of --tls-cert.")
@service_options(speed=False)
@session_options()
def phones(host: str, port: int, enrol_code: str | None, admin_token: str | None,
           tls_cert: Path | None, tls_key: Path | None, settings: SessionSettings,
           service: dict) -> None:
    """Serve the phone page and publish every phone utterance on the bus.

    Phones open the printed link (show it as a QR code), register with the enrolment code,
    and send what they heard over a WebSocket; utterances go out as netrobot.AsrUtterance
    on netrobot/<site>/speech/utterance/<device_id>. Browsers give speech recognition only
    to secure pages: use --tls-cert/--tls-key on a LAN, or open it on localhost.
    """
    from netrobot.phones.config import PhoneIngestConfig, generate_code
    from netrobot.phones.service import PhoneIngestService

    config = PhoneIngestConfig(host=host, port=port, enrol_code=enrol_code or generate_code(),
                               admin_token=admin_token, tls_cert=tls_cert, tls_key=tls_key)
    stop = stop_event()
    with open_session(settings) as session, \
            PhoneIngestService(session, config, site=settings.site, **service) as ingest:
        click.echo(f"phones: open {ingest.enrol_url}", err=True)
        if enrol_code is None:
            click.echo(f"phones: enrolment code {config.enrol_code}", err=True)
        if admin_token is None:
            click.echo("phones: operator assignments disabled (no --admin-token)", err=True)
        stop.wait()


COMMANDS = [phones]
