"""A site's security material and the Zenoh config sections that use it.

Three layers, each switched on by the topology's ``security`` / ``acl``:

* **TLS, mutual** (``security.tls``): every link is ``tls/``; the router presents
  ``<router>.pem`` and every client ``<host>.pem``, both signed by the site CA
  (``netrobot deploy certs``), and each side checks the other against ``ca.pem``. Mutual
  TLS because every host gets a certificate anyway: a stolen password alone does not open a
  session, and the ACL ties each user to its certificate's common name (the host name).
* **user/password** (``security.auth``): each host is the Zenoh user named after it; the
  router checks ``<secrets_dir>/users.txt`` (``user:password`` lines, ``netrobot deploy
  secrets``). Zenoh reads a client's password only from its config, so the rendered
  ``client.json5`` holds it (written 0600).
* **access control** (``acl``): on the router, default deny. A host listed in ``acl`` may
  publish (put, delete, liveliness tokens, queryables and their replies) only on the keys
  of its own services (:mod:`netrobot.deploy.manifest`: the tracker's host on
  ``perception/track/*``, a detector's on its sensor's detections, each service's host on
  that service's liveliness token and health), plus its ``put`` keys, which may not touch
  another host's service keys nor ``system/**``; it may read (subscribe, query, liveliness
  subscribe / query, and receive those) on its ``subscribe`` keys and on
  ``netrobot/<site>/system/**``, so ``netrobot status`` sees every service but no host can
  pass for another's (any host may put on ``system/probe/*``, which no service reads: the
  security probes' barriers). A host not listed may do anything. Keys in ``acl`` are relative to
  ``netrobot/<site>/``.

Zenoh 1.x ACL facts this relies on (checked against zenoh 1.10): a rule matches a message
only when the rule's key expression *includes* the message's, so a subscriber on a superset
(``netrobot/**``) of a host's allowed keys is refused as a whole; with ``default_permission:
deny`` the router also filters what it sends (egress), and a client's declared publisher
only sends once the router has told it about a matching subscriber, so subscriber and
queryable declarations flow to every host (``**``, metadata only).

Everything here is pure except :func:`write_certs` and :func:`write_secrets`, which the CLI
calls, and which never overwrite a file unless asked to.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
import secrets
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

import zenoh
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from netrobot import keys
from netrobot.deploy import manifest
from netrobot.deploy.topology import Topology
from netrobot.errors import ConfigError

CA_CERT = "ca.pem"
CA_KEY = "ca.key"
"""The CA's private key: stays where ``netrobot deploy certs`` ran, never on a shop host."""
USERS_FILE = "users.txt"
CA_DAYS = 3650
HOST_DAYS = 825

WRITE_MESSAGES = ["declare_queryable", "delete", "liveliness_token", "put", "reply"]
"""What a host does on its ``put`` keys (ingress at the router)."""
READ_MESSAGES = ["declare_liveliness_subscriber", "declare_subscriber", "liveliness_query",
                 "query"]
"""What a host does on its ``subscribe`` keys (ingress at the router)."""
DELIVERED_MESSAGES = ["delete", "liveliness_token", "put", "reply"]
"""What the router sends a host on its ``subscribe`` keys (egress)."""
ALL_MESSAGES = sorted({*WRITE_MESSAGES, *READ_MESSAGES, "query"})
PROBE_KEYS = "system/probe"
"""Where any authenticated host may put (:mod:`netrobot.deploy.probe`'s barriers): no service
reads these keys, so a put there claims nothing."""


# -- paths -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class CertPaths:
    """Where a host finds its TLS material (``security.certs_dir`` on that host)."""

    ca: str
    cert: str
    key: str


def cert_paths(topology: Topology, host: str) -> CertPaths:
    topology.host(host)
    base = PurePosixPath(topology.security.certs_dir)
    return CertPaths(str(base / CA_CERT), str(base / f"{host}.pem"), str(base / f"{host}.key"))


def users_file_path(topology: Topology) -> str:
    """The router's user/password dictionary, on the router host."""
    return str(PurePosixPath(topology.security.secrets_dir) / USERS_FILE)


def host_users_file_path(topology: Topology, host: str) -> str:
    """An edge router's dictionary: its own host's ``user:password`` only, so the host's
    services (which carry the host's credentials) may connect to it on loopback."""
    return str(PurePosixPath(topology.security.secrets_dir) / f"{host}.users")


def host_names(topology: Topology, host: str) -> list[str]:
    """The names a host's certificate is valid for: its address, its name and loopback (the
    router host's own services reach the router through 127.0.0.1)."""
    names = [topology.host(host).address, host, "127.0.0.1", "localhost"]
    return list(dict.fromkeys(names))


def site_key(topology: Topology, relative: str) -> str:
    """``perception/**`` -> ``netrobot/<site>/perception/**``, checked as a key expression."""
    full = f"{keys.ROOT}/{topology.site_name}/{relative.strip('/')}"
    try:
        zenoh.KeyExpr(full)
    except (zenoh.ZError, ValueError) as exc:
        reason = str(exc).split(" at /")[0]  # drop the Rust source location
        raise ConfigError(f"acl key {relative!r} is not a valid key expression: {reason}"
                          ) from None
    return full


# -- Zenoh config sections (pure) ------------------------------------------------------------
def client_security(topology: Topology, host: str,
                    secrets_by_host: Mapping[str, str] | None) -> dict[str, Any]:
    """The ``transport`` section of ``host``'s client config ({} when security is off)."""
    sec = topology.security
    transport: dict[str, Any] = {}
    if sec.tls:
        paths = cert_paths(topology, host)
        transport["link"] = {
            "protocols": ["tls"],
            "tls": {"root_ca_certificate": paths.ca, "enable_mtls": True,
                    "connect_certificate": paths.cert, "connect_private_key": paths.key,
                    "verify_name_on_connect": True},
        }
    if sec.auth:
        password = (secrets_by_host or {}).get(host)
        if not password:
            raise ConfigError(
                f"security.auth is on but there is no password for host {host!r}: render with "
                f"the secrets of 'netrobot deploy secrets' (--secrets DIR)")
        transport["auth"] = {"usrpwd": {"user": host, "password": password}}
    return transport


def router_security(topology: Topology) -> dict[str, Any]:
    """The ``transport`` section of the router's config ({} when security is off)."""
    sec = topology.security
    transport: dict[str, Any] = {}
    if sec.tls:
        paths = cert_paths(topology, topology.router)
        transport["link"] = {
            "protocols": ["tls"],
            "tls": {"root_ca_certificate": paths.ca, "enable_mtls": True,
                    "listen_certificate": paths.cert, "listen_private_key": paths.key},
        }
    if sec.auth:
        transport["auth"] = {"usrpwd": {"dictionary_file": users_file_path(topology)}}
    return transport


def access_control(topology: Topology) -> dict[str, Any] | None:
    """The router's ``access_control`` section, or None when the topology has no ``acl``."""
    if not topology.acl:
        return None
    tls = topology.security.tls
    system = site_key(topology, "system/**")

    def subject(host: str) -> dict[str, Any]:
        # with mutual TLS a user counts only with its own host's certificate
        entry: dict[str, Any] = {"id": host, "usernames": [host]}
        if tls:
            entry["cert_common_names"] = [host]
        return entry

    def rule(rule_id: str, flow: str, messages: list[str], key_exprs: list[str]
             ) -> dict[str, Any]:
        return {"id": rule_id, "permission": "allow", "flows": [flow],
                "messages": messages, "key_exprs": key_exprs}

    rules = [
        rule("system-read", "ingress", READ_MESSAGES, [system]),
        rule("system-delivered", "egress", DELIVERED_MESSAGES, [system]),
        rule("probe", "ingress", ["put"], [site_key(topology, f"{PROBE_KEYS}/*")]),
        rule("declarations", "egress", ["declare_queryable", "declare_subscriber"], ["**"]),
    ]
    subjects, policies = [], []
    for host in sorted(topology.acl):
        spec = topology.acl[host]
        put = sorted({site_key(topology, k) for k in put_keys(topology, host)})
        sub = sorted({site_key(topology, k) for k in spec.subscribe})
        ids = ["system-read", "system-delivered", "probe", "declarations"]
        if put:
            rules.append(rule(f"{host}-put", "ingress", WRITE_MESSAGES, put))
            rules.append(rule(f"{host}-queried", "egress", ["query"], put))
            ids += [f"{host}-put", f"{host}-queried"]
        if sub:
            rules.append(rule(f"{host}-subscribe", "ingress", READ_MESSAGES, sub))
            rules.append(rule(f"{host}-delivered", "egress", DELIVERED_MESSAGES, sub))
            ids += [f"{host}-subscribe", f"{host}-delivered"]
        subjects.append(subject(host))
        policies.append({"id": host, "rules": ids, "subjects": [host]})
    free = sorted(set(topology.hosts) - set(topology.acl))
    if free:
        rules.append({"id": "unrestricted", "permission": "allow",
                      "flows": ["egress", "ingress"], "messages": ALL_MESSAGES,
                      "key_exprs": ["**"]})
        subjects += [subject(host) for host in free]
        policies.append({"id": "unrestricted", "rules": ["unrestricted"], "subjects": free})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def put_keys(topology: Topology, host: str) -> list[str]:
    """What ``host`` may put on: its services' keys and its ``acl`` ``put`` keys, which may
    neither touch ``system/**`` nor another host's service keys (a :class:`ConfigError`
    names the clash)."""
    own = manifest.host_keys(topology, host)
    extra = topology.acl[host].put if host in topology.acl else []
    others = {k: f"{h}/{s.name}" for h in topology.hosts if h != host
              for s in topology.hosts[h].services if s.command in manifest.MANIFESTS
              for k in manifest.service_keys(topology, h, s)}
    for key in extra:
        mine = zenoh.KeyExpr(site_key(topology, key))
        if mine.intersects(zenoh.KeyExpr(site_key(topology, "system/**"))):
            raise ConfigError(f"acl: {host} may not put on {key!r}: liveliness and health "
                              f"keys are each service's own, given by the topology")
        for theirs, owner in sorted(others.items()):
            if mine.intersects(zenoh.KeyExpr(site_key(topology, theirs))):
                raise ConfigError(f"acl: {host} may not put on {key!r}: it includes "
                                  f"{theirs!r}, which service {owner} publishes")
    return sorted({*own, *extra})


# -- certificates ----------------------------------------------------------------------------
def _pem_key(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _pem_cert(cert: x509.Certificate) -> bytes:
    return cert.public_bytes(serialization.Encoding.PEM)


def _validity(days: int) -> tuple[datetime.datetime, datetime.datetime]:
    now = datetime.datetime.now(datetime.UTC)
    return now - datetime.timedelta(hours=1), now + datetime.timedelta(days=days)


def new_ca(site: str, *, days: int = CA_DAYS
           ) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """A self-signed site CA (ECDSA P-256: small, fast, and what rustls accepts)."""
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "netrobot"),
                      x509.NameAttribute(NameOID.COMMON_NAME, f"netrobot {site} CA")])
    start, end = _validity(days)
    usage = x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                          content_commitment=False, key_encipherment=False,
                          data_encipherment=False, key_agreement=False, encipher_only=False,
                          decipher_only=False)
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(start).not_valid_after(end)
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(usage, critical=True)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                           critical=False)
            .sign(key, hashes.SHA256()))
    return key, cert


def issue_host_cert(ca_key: ec.EllipticCurvePrivateKey, ca_cert: x509.Certificate, host: str,
                    names: list[str], *, days: int = HOST_DAYS
                    ) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """A host certificate signed by the CA: common name = host (the ACL matches it), SANs =
    ``names`` (IPs as IP SANs), usable as TLS server and client (mutual TLS)."""
    key = ec.generate_private_key(ec.SECP256R1())
    sans: list[x509.GeneralName] = []
    for name in names:
        try:
            sans.append(x509.IPAddress(ipaddress.ip_address(name)))
        except ValueError:
            sans.append(x509.DNSName(name))
    start, end = _validity(days)
    usage = x509.KeyUsage(digital_signature=True, key_cert_sign=False, crl_sign=False,
                          content_commitment=False, key_encipherment=False,
                          data_encipherment=False, key_agreement=True, encipher_only=False,
                          decipher_only=False)
    cert = (x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, host)]))
            .issuer_name(ca_cert.subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(start).not_valid_after(end)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(usage, critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                  ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .add_extension(x509.SubjectAlternativeName(sans), critical=False)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(
                ca_key.public_key()), critical=False)
            .sign(ca_key, hashes.SHA256()))
    return key, cert


def _write_new(path: Path, data: bytes, *, private: bool, force: bool) -> bool:
    """Write ``path`` unless it exists (and not ``force``); private files are 0600."""
    if path.exists() and not force:
        return False
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if private else 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(tmp, 0o600 if private else 0o644)
    tmp.replace(path)
    return True


def write_certs(topology: Topology, out_dir: str | Path, *, force: bool = False,
                ca_days: int = CA_DAYS, host_days: int = HOST_DAYS) -> list[Path]:
    """The site CA and every host's certificate and key in ``out_dir``; returns what it wrote.

    Existing files are kept unless ``force``: an existing CA signs the certificates of hosts
    added later, so the rest of the site keeps working. A new CA reissues every host's.
    """
    out = Path(out_dir)
    ca_cert_path, ca_key_path = out / CA_CERT, out / CA_KEY
    written: list[Path] = []
    ca: tuple[ec.EllipticCurvePrivateKey, x509.Certificate] | None = None
    if force or not (ca_cert_path.exists() or ca_key_path.exists()):
        ca = new_ca(topology.site_name, days=ca_days)
        _write_new(ca_key_path, _pem_key(ca[0]), private=True, force=True)
        _write_new(ca_cert_path, _pem_cert(ca[1]), private=False, force=True)
        written += [ca_cert_path, ca_key_path]
        force = True  # certificates of an older CA would no longer verify
    todo = [h for h in sorted(topology.hosts)
            if force or not ((out / f"{h}.pem").exists() and (out / f"{h}.key").exists())]
    if todo and ca is None:
        ca = _load_ca(ca_cert_path, ca_key_path, todo)
    for host in todo:
        assert ca is not None
        key, cert = issue_host_cert(ca[0], ca[1], host, host_names(topology, host),
                                    days=host_days)
        _write_new(out / f"{host}.key", _pem_key(key), private=True, force=True)
        _write_new(out / f"{host}.pem", _pem_cert(cert), private=False, force=True)
        written += [out / f"{host}.pem", out / f"{host}.key"]
    return written


def _load_ca(cert_path: Path, key_path: Path, todo: list[str]
             ) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    if not (cert_path.exists() and key_path.exists()):
        raise ConfigError(f"{cert_path.parent} has only one of {CA_CERT} and {CA_KEY}: cannot "
                          f"sign certificates for {todo}; use --force for a new CA")
    ca_cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
    ca_key = serialization.load_pem_private_key(key_path.read_bytes(), password=None)
    if not isinstance(ca_key, ec.EllipticCurvePrivateKey):
        raise ConfigError(f"{key_path} is not an EC private key")
    return ca_key, ca_cert


# -- passwords -------------------------------------------------------------------------------
def new_password() -> str:
    """32 URL-safe characters (no ':' so it fits the ``user:password`` dictionary)."""
    return secrets.token_urlsafe(24)


def users_file(passwords: Mapping[str, str]) -> str:
    """The router's dictionary file: one ``user:password`` line per host, sorted."""
    for host, password in passwords.items():
        if ":" in host or ":" in password or "\n" in password:
            raise ConfigError(f"password of {host!r} must not contain ':' or a newline")
    return "".join(f"{host}:{passwords[host]}\n" for host in sorted(passwords))


def write_secrets(topology: Topology, out_dir: str | Path, *, force: bool = False
                  ) -> list[Path]:
    """``<host>.password`` for every host (kept when present, unless ``force``), the
    router's ``users.txt`` built from them and ``<host>.users`` (just that host) for every
    host with an edge router (rewritten when they would change); all 0600."""
    out = Path(out_dir)
    written = []
    for host in sorted(topology.hosts):
        path = out / f"{host}.password"
        if _write_new(path, (new_password() + "\n").encode(), private=True, force=force):
            written.append(path)
    passwords = read_secrets(topology, out)
    dictionaries = {out / USERS_FILE: users_file(passwords)}
    for host, spec in topology.hosts.items():
        if host != topology.router and any(s.command == "router" for s in spec.services):
            dictionaries[out / f"{host}.users"] = users_file({host: passwords[host]})
    for path, text in sorted(dictionaries.items()):
        if not path.exists() or path.read_text() != text:
            _write_new(path, text.encode(), private=True, force=True)
            written.append(path)
    return written


def read_secrets(topology: Topology, secrets_dir: str | Path) -> dict[str, str]:
    """Every host's password from ``<secrets_dir>/<host>.password``."""
    base = Path(secrets_dir)
    missing = [str(base / f"{h}.password") for h in sorted(topology.hosts)
               if not (base / f"{h}.password").is_file()]
    if missing:
        raise ConfigError(f"missing password files: {', '.join(missing)} "
                          f"(netrobot deploy secrets TOPOLOGY -o {base})")
    passwords = {h: (base / f"{h}.password").read_text().strip() for h in topology.hosts}
    empty = sorted(h for h, p in passwords.items() if not p)
    if empty:
        raise ConfigError(f"empty password files in {base} for {empty}")
    return passwords
