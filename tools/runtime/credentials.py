"""``commap credentials DIR`` and the secure mode (``--credentials DIR``): mutual TLS and
Zenoh access control, one certificate and one rule set per robot (docs/security.md).

``DIR`` holds a certificate authority (``ca.pem``; its key ``ca.key`` signs the others and
belongs on no robot) and, per role, ``<role>.pem`` / ``<role>.key`` whose common name is
``commap-<role>``. Every process trusts only the CA; the world's router requires a client
certificate (mTLS), and its access-control rules, whose subjects are the common names, let each
role publish, subscribe, answer and declare tokens on its own keys only. The world's certificate
names the hosts robots may reach it by (``--host``), and robots check that name.

A team (``--seekers M --supporters K``) has one certificate per robot: robot 0 of a role keeps
the pair's files (``seeker.pem``, common name ``commap-seeker``), robot I > 0 has its own
(``seeker-1.pem``, ``commap-seeker-1``), and the router's rules let each publish only its own
keys and receive only its own Senses (:func:`access_control` of the run's team): supporter/1
cannot publish as supporter/0 or as a Seeker, and each true-map window reaches only its robot.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
import socket
from pathlib import Path
from typing import Any

import zenoh

from protocol import keys

from .errors import NetError

ROLES = ("world", "seeker", "supporter")
VALID_DAYS = 825  # the longest validity common TLS clients accept for a leaf certificate
R = "commap/*"  # any run: run ids are one key chunk


def common_name(role: str) -> str:
    return f"commap-{role}"


def stem(role: str, index: int = 0) -> str:
    """The file stem (and common-name suffix) of robot ``index`` of ``role``."""
    return role if index == 0 else f"{role}-{index}"


def robot_stems(seekers: int = 1, supporters: int = 1) -> list[str]:
    """The world's and every robot's file stem, in the order :func:`create` writes them."""
    out = ["world"] + [stem("seeker", i) for i in range(seekers)]
    return out + [stem("supporter", j) for j in range(supporters)]


def file_names(seekers: int = 1, supporters: int = 1) -> list[str]:
    """The files :func:`create` writes: the CA's certificate and key, a pair per robot."""
    return ["ca.pem", "ca.key"] + [
        f"{r}.{e}" for r in robot_stems(seekers, supporters) for e in ("pem", "key")
    ]


def create(directory: Path, hosts: list[str], seekers: int = 1, supporters: int = 1) -> list[Path]:
    """Write a CA and one key pair per robot (and the world's) into ``directory``, refusing
    to overwrite."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    directory.mkdir(parents=True, exist_ok=True)
    robots = robot_stems(seekers, supporters)
    names = file_names(seekers, supporters)
    taken = [n for n in names if (directory / n).exists()]
    if taken:
        raise NetError(
            f"{directory} already holds {', '.join(taken)}; give an empty directory "
            "(credentials are never overwritten)"
        )
    now = datetime.datetime.now(datetime.UTC)
    start, end = now - datetime.timedelta(hours=1), now + datetime.timedelta(days=VALID_DAYS)

    def name(cn: str) -> x509.Name:
        return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (
        x509.CertificateBuilder()
        .subject_name(name("commap-ca"))
        .issuer_name(name("commap-ca"))
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(end)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(False, False, False, False, False, True, True, False, False),
            critical=True,
        )
        .sign(ca_key, hashes.SHA256())
    )
    files: dict[str, bytes] = {"ca.pem": ca.public_bytes(serialization.Encoding.PEM)}
    files["ca.key"] = _key_pem(ca_key)
    for role in robots:
        key = ec.generate_private_key(ec.SECP256R1())
        sans: list[x509.GeneralName] = []
        for h in hosts if role == "world" else [common_name(role)]:
            try:
                sans.append(x509.IPAddress(ipaddress.ip_address(h)))
            except ValueError:
                sans.append(x509.DNSName(h))
        cert = (
            x509.CertificateBuilder()
            .subject_name(name(common_name(role)))
            .issuer_name(ca.subject)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(start)
            .not_valid_after(end)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.SubjectAlternativeName(sans), critical=False)
            .add_extension(
                x509.ExtendedKeyUsage(
                    [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
                ),
                critical=False,
            )
            .sign(ca_key, hashes.SHA256())
        )
        files[f"{role}.pem"] = cert.public_bytes(serialization.Encoding.PEM)
        files[f"{role}.key"] = _key_pem(key)
    written = []
    for n, data in files.items():
        path = directory / n
        fd = os.open(
            path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600 if n.endswith(".key") else 0o644
        )
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        written.append(path)
    return written


def _key_pem(key: Any) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return bytes(
        key.private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.PKCS8,
            serialization.NoEncryption(),
        )
    )


def default_hosts() -> list[str]:
    return sorted({"localhost", "127.0.0.1", socket.gethostname()})


def _files(directory: Path, role: str) -> tuple[str, str, str]:
    paths = [directory / "ca.pem", directory / f"{role}.pem", directory / f"{role}.key"]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise NetError(
            f"--credentials {directory}: missing {', '.join(missing)}; make them with "
            f"`commap credentials {directory}` and copy ca.pem, {role}.pem and {role}.key"
        )
    return str(paths[0]), str(paths[1]), str(paths[2])


def tls_endpoint(endpoint: str) -> str:
    """The secure mode speaks TLS: a ``tcp/`` endpoint becomes ``tls/`` on the same address."""
    return "tls/" + endpoint.removeprefix("tcp/") if endpoint.startswith("tcp/") else endpoint


def secure(
    conf: zenoh.Config, directory: Path, role: str, team: tuple[int, int, bool] | None = None
) -> None:
    """Turn ``conf`` into ``role``'s secure configuration (``role`` a file stem: ``world``,
    ``seeker``, ``supporter-2``): mTLS with its certificate and, for the world, the
    access-control rules of every robot of the run (``team``: M Seekers, K Supporters)."""
    ca, cert, key = _files(directory, role)
    side = "listen" if role == "world" else "connect"
    for k, v in {
        "root_ca_certificate": ca,
        f"{side}_certificate": cert,
        f"{side}_private_key": key,
        "enable_mtls": True,
        "verify_name_on_connect": True,
    }.items():
        conf.insert_json5(f"transport/link/tls/{k}", json.dumps(v))
    conf.insert_json5("transport/link/protocols", json.dumps(["tls"]))
    if role == "world":
        conf.insert_json5("access_control", json.dumps(access_control(*(team or (1, 1, False)))))


def _rule(rid: str, flow: str, messages: list[str], key_exprs: list[str]) -> dict[str, Any]:
    return {
        "id": rid,
        "permission": "allow",
        "flows": [flow],
        "messages": messages,
        "key_exprs": key_exprs,
    }


# what each robot publishes and what it receives, by key suffix (the world is the router: its
# own session is not behind a face, the rules govern what the robots' faces send in and get out)
def robot_keys(
    seekers: int = 1, supporters: int = 1, team: bool | None = None
) -> dict[str, tuple[list[str], list[str]]]:
    """Per robot name: the key suffixes it publishes and those it receives (a pair's names and
    keys, docs/protocol.md §10, unless ``team``, §14; by default a team when M or K > 1)."""
    team = seekers > 1 or supporters > 1 if team is None else team
    sk = [keys.robot("seeker", i, team) for i in range(seekers)]
    sp = [keys.robot("supporter", j, team) for j in range(supporters)]
    link = (lambda n: n) if team else (lambda n: None)
    out = {}
    for n in sk:
        mine = [keys.kind_abstraction(link(s), link(n)) for s in sp]
        out[n] = (
            [keys.kind_path(link(n)), keys.kind_move(link(n)), "abort", f"report/{n}"],
            [f"sense/{n}", *mine, "end", "abort"],
        )
    for s in sp:
        others = [keys.kind_abstraction(link(o), link(n)) for o in sp if o != s for n in sk]
        out[s] = (
            # a pair's Supporter also flies the scout route: its fly (docs/protocol.md §1.1)
            [
                *(keys.kind_abstraction(link(s), link(n)) for n in sk),
                *([] if team else ["fly"]),
                "abort",
                f"report/{s}",
            ],
            [f"sense/{s}", *(keys.kind_path(link(n)) for n in sk), *others, "end", "abort"],
        )
    return out


def access_control(
    seekers: int = 1, supporters: int = 1, team: bool | None = None
) -> dict[str, Any]:
    """Zenoh's ``access_control`` for the world's router: deny by default, one rule set per
    robot, whose subject is its certificate's common name."""
    rules, subjects, policies = [], [], []
    for name, (pub, sub) in robot_keys(seekers, supporters, team).items():
        role, _, index = name.partition("/")
        cn = stem(role, int(index or 0))
        out = [f"{R}/{k}" for k in pub]
        inp = [f"{R}/{k}" for k in sub]
        hello, mine, world = f"{R}/hello/{name}", f"{R}/alive/{name}", f"{R}/alive/world"
        ids = [f"{cn}-{n}" for n in ("put", "learn", "listen", "get", "hello", "live", "watch")]
        rules += [
            _rule(ids[0], "ingress", ["put"], out),
            _rule(ids[1], "egress", ["declare_subscriber"], out),  # it learns who listens
            _rule(ids[2], "ingress", ["declare_subscriber"], inp),
            _rule(ids[3], "egress", ["put"], inp),
            _rule(ids[4], "ingress", ["declare_queryable", "reply"], [hello]),
            _rule(f"{cn}-asked", "egress", ["query"], [hello]),
            _rule(ids[5], "ingress", ["liveliness_token"], [mine]),
            _rule(
                ids[6], "ingress", ["declare_liveliness_subscriber", "liveliness_query"], [world]
            ),
            _rule(f"{cn}-sees", "egress", ["liveliness_token", "reply"], [world]),
        ]
        subjects.append({"id": cn, "cert_common_names": [common_name(cn)]})
        policies.append({"id": cn, "rules": [*ids, f"{cn}-asked", f"{cn}-sees"], "subjects": [cn]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }
