"""X.509 certificates the testbed makes itself (no rclpy here; the ``cryptography`` package).

* :func:`self_signed`: a one-day certificate for one loopback address, made when the Foxglove
  bridge starts, that only its gate trusts (:mod:`acld_bringup.foxglove_gate`);
* :func:`write_cluster_files`: a private certificate authority and one certificate per role of a
  Dask cluster (scheduler, worker, client), for mutual TLS between the experiment's hosts::

      python -m acld_bringup.certificates DIR --host 10.0.0.5 --host lab-node-2

  writes ``DIR/ca.pem`` and ``DIR/{scheduler,worker,client}.pem`` with their ``-key.pem``
  (keys readable by their owner only). Every host gets ``ca.pem`` and the files of its role;
  the CA's own key (``ca-key.pem``) signs new certificates and should stay off the cluster.
"""

from __future__ import annotations

import argparse
import datetime
import ipaddress
import os
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path

#: The roles of a Dask cluster, each with its own certificate.
ROLES = ("scheduler", "worker", "client")
#: Validity of the cluster's certificates, days.
CLUSTER_DAYS = 365


def _names(hosts: Iterable[str]):
    from cryptography import x509

    names = []
    for host in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            names.append(x509.DNSName(host))
    return names


def _certificate(subject: str, key, issuer, issuer_key, hosts: Sequence[str], days: float, ca: bool):
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import NameOID

    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, subject)])
    now = datetime.datetime.now(datetime.timezone.utc)
    builder = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(issuer or name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=ca, path_length=None), critical=True)
    )
    if hosts:
        builder = builder.add_extension(x509.SubjectAlternativeName(_names(hosts)), critical=False)
    return builder.sign(issuer_key or key, hashes.SHA256())


def _pem(cert=None, key=None) -> bytes:
    from cryptography.hazmat.primitives import serialization

    if cert is not None:
        return cert.public_bytes(serialization.Encoding.PEM)
    return key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
    )


def self_signed(host: str, days: float = 1.0) -> tuple[bytes, bytes]:
    """A self-signed certificate for ``host`` (an IP address or name) and its key.

    Returns
    -------
    (cert_pem, key_pem) : tuple of bytes
        PEM certificate and PKCS#8 private key.
    """
    from cryptography.hazmat.primitives.asymmetric import ec

    key = ec.generate_private_key(ec.SECP256R1())
    cert = _certificate("acld testbed (this run only)", key, None, None, [host], days, ca=False)
    return _pem(cert=cert), _pem(key=key)


def write_cluster_files(directory: str | os.PathLike, hosts: Sequence[str]) -> dict[str, Path]:
    """A CA and a certificate per role (:data:`ROLES`) valid for ``hosts``, written as PEM.

    Returns
    -------
    dict of str to Path
        ``ca``, ``ca-key`` and, per role, ``ROLE`` and ``ROLE-key``.

    Raises
    ------
    FileExistsError
        A file of the set exists already (nothing is overwritten).
    """
    from cryptography.hazmat.primitives.asymmetric import ec

    folder = Path(directory)
    names = ["ca", "ca-key", *(f"{role}{suffix}" for role in ROLES for suffix in ("", "-key"))]
    paths = {name: folder / f"{name}.pem" for name in names}
    existing = [str(p) for p in paths.values() if p.exists()]
    if existing:
        raise FileExistsError(f"refusing to overwrite {', '.join(existing)}")
    folder.mkdir(parents=True, exist_ok=True)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = _certificate("acld testbed cluster CA", ca_key, None, None, (), CLUSTER_DAYS, ca=True)
    contents = {"ca": _pem(cert=ca), "ca-key": _pem(key=ca_key)}
    for role in ROLES:
        key = ec.generate_private_key(ec.SECP256R1())
        cert = _certificate(f"acld {role}", key, ca.subject, ca_key, hosts, CLUSTER_DAYS, ca=False)
        contents[role], contents[f"{role}-key"] = _pem(cert=cert), _pem(key=key)
    for name, data in contents.items():
        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL
        with os.fdopen(os.open(paths[name], flags, 0o600 if name.endswith("-key") else 0o644), "wb") as f:
            f.write(data)
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m acld_bringup.certificates",
        description="Write a CA and scheduler, worker and client certificates for a Dask cluster over TLS.",
    )
    parser.add_argument("directory", help="folder to write the PEM files into (created)")
    parser.add_argument(
        "--host",
        action="append",
        default=[],
        help="address or name the scheduler and workers are reached at (repeat for each host)",
    )
    args = parser.parse_args(argv)
    if not args.host:
        parser.error("give at least one --host (the scheduler's address)")
    try:
        paths = write_cluster_files(args.directory, args.host)
    except (FileExistsError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {', '.join(sorted(p.name for p in paths.values()))} to {args.directory}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
