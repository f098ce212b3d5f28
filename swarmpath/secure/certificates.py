"""``swarmpath secure init DIR [--hosts NAME=ADDR ...]``: a certificate authority, a certificate per role and a
Zenoh configuration per role, for a bus with mutual TLS and access control.

Every process proves its role with a certificate the lab's own authority signed (common name
``swarmpath-ROLE``); the routers check it (mutual TLS) and apply the access rules of :mod:`swarmpath.secure.acl`
to whatever each role sends and receives. Services are Zenoh clients of the router on their own host
and listen nowhere, so nothing reaches them but through a router.

Written: ``ca.pem`` (the authority; its key ``ca.key``), ``ROLE.pem``/``ROLE.key`` per role, ``ROLE.json5``
per service role (connects to ``tls/localhost:7447``) and a router configuration per host,
``router-NAME.json5`` (listens on the host's address and on loopback, connects to the other hosts'
routers), and ``router.json5`` (loopback only: one machine, as ``swarmpath run --secure`` flies). Keys
are owner-only (0600), the directory 0700.
"""

from __future__ import annotations

import argparse
import datetime
import ipaddress
import json
import os
import re
import sys
from pathlib import Path

from shared.keys import DEFAULT_NAMESPACE, Keys
from shared.zenoh_config import MAX_MESSAGE_BYTES
from swarmpath.secure.acl import ROLES, SERVICE_ROLES, access_control, grants_ros2_commands

CN_PREFIX = "swarmpath-"
ROUTER_PORT = 7447
DEFAULT_DAYS = 365
KEY_MODE = 0o600
DIR_MODE = 0o700
_HOST = re.compile(r"^[A-Za-z0-9_\-]{1,32}$")


class SecureError(ValueError):
    """A flag or directory ``secure init`` cannot use; one line."""


def common_name(role: str) -> str:
    return f"{CN_PREFIX}{role}"


def parse_hosts(items: list[str]) -> dict[str, str]:
    """``NAME=ADDR`` pairs (ADDR an IP address) -> {name: addr}, in order."""
    hosts: dict[str, str] = {}
    for item in items:
        name, sep, addr = item.partition("=")
        if not sep or not _HOST.match(name):
            raise SecureError(f"--hosts {item!r}: expected NAME=ADDR (NAME: 1-32 letters, digits, '_' or '-')")
        try:
            ipaddress.ip_address(addr)
        except ValueError:
            raise SecureError(f"--hosts {item!r}: {addr!r} is not an IP address") from None
        if name in hosts:
            raise SecureError(f"--hosts: {name} given twice")
        hosts[name] = addr
    return hosts


def _write_private(path: Path, data: bytes) -> None:
    """Create ``path`` owner-only before anything is written to it."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, KEY_MODE)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, KEY_MODE)


def _certificates(directory: Path, addresses: list[str], days: int) -> None:
    """The authority and one certificate per role; the router's names every address it may be reached at."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    now = datetime.datetime.now(datetime.UTC)
    until = now + datetime.timedelta(days=days)
    pem = serialization.Encoding.PEM

    def name(cn: str) -> x509.Name:
        return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "SwarmPath lab"),
                          x509.NameAttribute(NameOID.COMMON_NAME, cn)])

    def private_bytes(key: ec.EllipticCurvePrivateKey) -> bytes:
        return key.private_bytes(pem, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = name(f"{CN_PREFIX}ca")
    ca = (x509.CertificateBuilder().subject_name(ca_name).issuer_name(ca_name).public_key(ca_key.public_key())
          .serial_number(x509.random_serial_number()).not_valid_before(now).not_valid_after(until)
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(x509.KeyUsage(digital_signature=False, content_commitment=False, key_encipherment=False,
                                       data_encipherment=False, key_agreement=False, key_cert_sign=True,
                                       crl_sign=True, encipher_only=False, decipher_only=False), critical=True)
          .sign(ca_key, hashes.SHA256()))
    _write_private(directory / "ca.key", private_bytes(ca_key))
    (directory / "ca.pem").write_bytes(ca.public_bytes(pem))
    for role in ROLES:
        key = ec.generate_private_key(ec.SECP256R1())
        dns = ["localhost", common_name(role)]
        ips = ["127.0.0.1", *addresses] if role == "router" else []
        san = [x509.DNSName(d) for d in dns] + [x509.IPAddress(ipaddress.ip_address(a)) for a in dict.fromkeys(ips)]
        cert = (x509.CertificateBuilder().subject_name(name(common_name(role))).issuer_name(ca_name)
                .public_key(key.public_key()).serial_number(x509.random_serial_number())
                .not_valid_before(now).not_valid_after(until)
                .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                .add_extension(x509.SubjectAlternativeName(san), critical=False)
                .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                      ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
                .sign(ca_key, hashes.SHA256()))
        _write_private(directory / f"{role}.key", private_bytes(key))
        (directory / f"{role}.pem").write_bytes(cert.public_bytes(pem))


def _tls(directory: Path, role: str) -> dict:
    """The TLS link settings of ``role``: our authority only, our certificate both ways, peers verified."""
    cert, key = str(directory / f"{role}.pem"), str(directory / f"{role}.key")
    return {"root_ca_certificate": str(directory / "ca.pem"), "enable_mtls": True, "verify_name_on_connect": True,
            "listen_certificate": cert, "listen_private_key": key,
            "connect_certificate": cert, "connect_private_key": key, "close_link_on_expiration": True}


def service_config(directory: Path, role: str) -> dict:
    """A service's (or the operator's) configuration: a client of the router on its own host, listening nowhere."""
    return {"mode": "client",
            "connect": {"endpoints": [f"tls/localhost:{ROUTER_PORT}"]},
            "listen": {"endpoints": []},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
            "transport": {"link": {"protocols": ["tls"], "tls": _tls(directory, role),
                                   "rx": {"max_message_size": MAX_MESSAGE_BYTES}}}}


def router_config(directory: Path, keys: Keys, listen: list[str], peers: list[str],
                  ros2_commands: bool = False) -> dict:
    """A router's configuration: TLS only, mutual authentication, the access rules, the other routers."""
    return {"mode": "router",
            "listen": {"endpoints": listen},
            "connect": {"endpoints": peers},
            "scouting": {"multicast": {"enabled": False}},
            "transport": {"link": {"protocols": ["tls"], "tls": _tls(directory, "router"),
                                   "rx": {"max_message_size": MAX_MESSAGE_BYTES}}},
            "access_control": access_control(keys, common_name, ros2_commands)}


def _json5(config: dict) -> str:
    header = "// written by swarmpath secure init; see docs/deployment.md\n"
    return header + json.dumps(config, indent=2) + "\n"


def init(directory: Path, hosts: dict[str, str], namespace: str = DEFAULT_NAMESPACE,
         days: int = DEFAULT_DAYS, ros2_commands: bool = False) -> list[Path]:
    """Write the authority, certificates and configurations into ``directory`` (new or empty); the files.
    ``ros2_commands``: the routers let the ROS 2 bridge send mission commands."""
    keys = Keys(namespace)
    if directory.exists() and any(directory.iterdir()):
        raise SecureError(f"{directory} is not empty; secure init never overwrites keys")
    if days <= 0:
        raise SecureError("--days must be positive")
    directory.mkdir(parents=True, exist_ok=True)
    os.chmod(directory, DIR_MODE)
    directory = directory.resolve()
    _certificates(directory, list(hosts.values()), days)
    for role in SERVICE_ROLES:
        (directory / f"{role}.json5").write_text(_json5(service_config(directory, role)))
    loopback = f"tls/127.0.0.1:{ROUTER_PORT}"  # router.json5: one machine (swarmpath run --secure)
    (directory / "router.json5").write_text(_json5(router_config(directory, keys, [loopback], [], ros2_commands)))
    for name, addr in hosts.items():
        others = [f"tls/{a}:{ROUTER_PORT}" for n, a in hosts.items() if n != name]
        config = router_config(directory, keys, [f"tls/{addr}:{ROUTER_PORT}", loopback], others, ros2_commands)
        (directory / f"router-{name}.json5").write_text(_json5(config))
    return sorted(directory.iterdir())


def check_certificates(directory: Path, role: str, now: datetime.datetime | None = None) -> str | None:
    """Why ``role``'s files in ``directory`` cannot be used (missing, expired, not yet valid), or None."""
    from cryptography import x509

    for path in (directory / "ca.pem", directory / f"{role}.pem", directory / f"{role}.key"):
        if not path.is_file():
            return f"{path}: missing (run swarmpath secure init {directory})"
    now = now or datetime.datetime.now(datetime.UTC)
    for path in (directory / "ca.pem", directory / f"{role}.pem"):
        try:
            cert = x509.load_pem_x509_certificate(path.read_bytes())
        except ValueError:
            return f"{path}: not a PEM certificate"
        if now > cert.not_valid_after_utc:
            return f"{path}: expired on {cert.not_valid_after_utc:%Y-%m-%d} (run swarmpath secure init again)"
        if now < cert.not_valid_before_utc:
            return f"{path}: not valid before {cert.not_valid_before_utc:%Y-%m-%d %H:%M} UTC (check this host's clock)"
    return None


def lab_grants_ros2_commands(directory: Path) -> bool:
    """Whether the lab in ``directory`` (its ``router.json5``) lets the ROS 2 bridge send mission commands."""
    try:
        text = (directory / "router.json5").read_text()
        config = json.loads("\n".join(line for line in text.splitlines() if not line.lstrip().startswith("//")))
    except (OSError, ValueError):
        return False
    return grants_ros2_commands(config)


def role_files_problem(directory: Path, roles: tuple[str, ...] | list[str]) -> str | None:
    """Why ``directory`` cannot secure ``roles`` (a config, certificate or key missing, a certificate expired), or
    None."""
    for role in roles:
        config = directory / f"{role}.json5"
        if not config.is_file():
            return f"{config}: missing (run swarmpath secure init {directory})"
        problem = check_certificates(directory, role)
        if problem:
            return problem
    return None


def add_secure_args(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="secure_command", required=True)
    init_parser = sub.add_parser("init", help="write a certificate authority, role certificates and Zenoh configs")
    init_parser.add_argument("directory", metavar="DIR")
    init_parser.add_argument("--hosts", nargs="*", default=[], metavar="NAME=ADDR",
                             help="lab machines running a router, e.g. mocap=10.0.0.2 radio=10.0.0.3 ws=10.0.0.4")
    init_parser.add_argument("--days", type=int, default=DEFAULT_DAYS,
                             help="certificate lifetime [days] (default %(default)s)")
    init_parser.add_argument("--namespace", default=DEFAULT_NAMESPACE,
                             help="key expression prefix (default %(default)s)")
    init_parser.add_argument("--ros2-commands", action="store_true",
                             help="let the ROS 2 bridge send mission commands (swarmpath run --ros2-commands): "
                                  "DDS authenticates no caller, so whoever reaches the lab's DDS may then command "
                                  "the swarm")


def secure(args: argparse.Namespace) -> int:
    """Entry point of ``swarmpath secure``; returns the exit code."""
    try:
        hosts = parse_hosts(args.hosts)
        files = init(Path(args.directory), hosts, args.namespace, args.days, args.ros2_commands)
    except (SecureError, ValueError, OSError) as exc:
        print(f"swarmpath secure init: {exc}", file=sys.stderr)
        return 2
    routers = [f.name for f in files if f.name.startswith("router") and f.suffix == ".json5"]
    print(f"wrote {len(files)} files to {args.directory}: ca.pem, a certificate and key per role "
          f"({', '.join(ROLES)}), configs {', '.join(routers)} and one per service role")
    return 0
