"""deploy certs, deploy secrets, deploy render: a topology's security material, Zenoh configs
and systemd units, written to a directory to copy onto the shop's machines."""

from __future__ import annotations

import difflib
import os
import shlex
from collections.abc import Iterable
from pathlib import Path

import click

from netrobot.cli.paths import OUTPUT_DIR
from netrobot.deploy import render as rendering
from netrobot.deploy import security, systemd
from netrobot.deploy.commands import service_argv
from netrobot.deploy.topology import Topology, load_topology
from netrobot.errors import ConfigError

topology_argument = click.argument(
    "topology_file", metavar="TOPOLOGY", type=click.Path(exists=True, dir_okay=False,
                                                         path_type=Path))
output_option = click.option("-o", "--output", required=True,
                             type=OUTPUT_DIR, help="Directory to write into (created).")
force_option = click.option("--force", is_flag=True, help="Replace files that already exist.")


def check_service_commands(topology: Topology, origin: str | Path) -> None:
    """Every service's command line parses with the real command's options, or a
    :class:`ConfigError` naming the service. Values are not checked: paths and models
    are the target host's, not this machine's."""
    root = click.get_current_context().find_root()
    group = root.command
    assert isinstance(group, click.Group)
    for host, spec in topology.hosts.items():
        for service in spec.services:
            where = f"{origin}: service {host}/{service.name}"
            command = group.get_command(root, service.command)
            if command is None:
                close = difflib.get_close_matches(service.command, group.list_commands(root), 1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                raise ConfigError(f"{where}: {service.command!r} is not a netrobot command{hint}")
            args = service_argv(topology, host, service, "CONFIG", executable="netrobot")[2:]
            try:
                command.make_parser(click.Context(command, info_name=service.command,
                                                  parent=root)).parse_args(args)
            except click.UsageError as exc:
                raise ConfigError(f"{where}: 'netrobot {service.command} "
                                  f"{shlex.join(service.args)}': {exc.format_message()}") from None


def _report(paths: Iterable[Path], what: str) -> None:
    paths = list(paths)
    for path in paths:
        click.echo(str(path))
    click.echo(f"{len(paths)} {what} written" if paths else f"no {what} written (all present; "
               f"--force replaces them)", err=True)


@click.group()
def deploy() -> None:
    """Security material, Zenoh configs and systemd units of a topology (deploy/shop.yaml)."""


@deploy.command()
@topology_argument
@output_option
@force_option
@click.option("--days", type=click.IntRange(1), default=security.HOST_DAYS, show_default=True,
              help="Validity of the host certificates.")
def certs(topology_file: Path, output: Path, force: bool, days: int) -> None:
    """A site CA and a certificate + key for every host, signed by it.

    Writes ca.pem, ca.key (keep it here: only ca.pem goes to the hosts), <host>.pem and
    <host>.key (0600); install ca.pem, <host>.pem and <host>.key in the host's
    security.certs_dir. Existing files are kept (the CA signs hosts added later).
    """
    topology = load_topology(topology_file)
    _report(security.write_certs(topology, output, force=force, host_days=days), "files")


@deploy.command()
@topology_argument
@output_option
@force_option
def secrets(topology_file: Path, output: Path, force: bool) -> None:
    """A random password per host (<host>.password) and the router's users.txt, all 0600.

    'deploy render --secrets DIR' puts each password in its host's client.json5; install
    users.txt in the router host's security.secrets_dir.
    """
    topology = load_topology(topology_file)
    _report(security.write_secrets(topology, output, force=force), "files")


@deploy.command("render")
@topology_argument
@output_option
@click.option("--secrets", "secrets_dir", type=click.Path(exists=True, file_okay=False,
                                                           path_type=Path),
              help="Directory of 'netrobot deploy secrets' (required with security.auth).")
@click.option("--config-root", default=systemd.DEFAULT_CONFIG_ROOT, show_default=True,
              help="Where the hosts keep their configs: the units use <root>/<host>/*.json5.")
@click.option("--executable", default=systemd.DEFAULT_EXECUTABLE, show_default=True,
              help="How the units run netrobot, e.g. /opt/netrobot/.venv/bin/netrobot.")
def render_command(topology_file: Path, output: Path, secrets_dir: Path | None,
                   config_root: str, executable: str) -> None:
    """Per host: OUTPUT/<host>/client.json5, router.json5 (router host) and
    systemd/netrobot-<service>.service + netrobot.target.

    Copy OUTPUT/<host>/*.json5 to <config-root>/<host>/ and OUTPUT/<host>/systemd/* to
    /etc/systemd/system/ on that host, then 'systemctl enable --now netrobot.target'.
    Existing files are replaced: they are derived from the topology.
    """
    topology = load_topology(topology_file)
    check_service_commands(topology, topology_file)
    passwords = None
    if topology.security.auth:
        if secrets_dir is None:
            raise ConfigError(f"{topology_file}: security.auth is on, so the client configs "
                              f"need the hosts' passwords: pass --secrets DIR (written by "
                              f"'netrobot deploy secrets {topology_file} -o DIR')")
        passwords = security.read_secrets(topology, secrets_dir)
    files = rendering.render(topology, passwords, config_root=config_root,
                             executable=executable)
    written = []
    for rel, text in files.items():
        path = output / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        mode = 0o600 if rendering.is_secret(rel, topology) else 0o644
        tmp = path.with_name(path.name + ".tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, mode)
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.chmod(tmp, mode)
        tmp.replace(path)
        written.append(path)
    _report(written, "files")


COMMANDS = [deploy]
