"""A throw-away certificate authority and certificates for trying Zenoh TLS on one host.

    python scripts/zenoh-trial-certs.py DIR [NAME ...]

writes ``DIR/ca.pem`` (the authority) and, per NAME (default ``gateway monitor``),
``DIR/NAME.pem`` and ``DIR/NAME.key``: an ECDSA P-256 certificate whose common name
is NAME (what a Zenoh access-control subject's ``cert_common_names`` matches), valid
for ``localhost`` and ``127.0.0.1``, for 30 days. The authority's key is not kept:
no further certificate can be signed by it. For a deployment, use your own PKI
(``docs/zenoh-security.md``).
"""

from __future__ import annotations

import datetime
import ipaddress
import sys
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

VALID_DAYS = 30


def _name(common_name: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _certificate(
    common_name: str,
    public_key: ec.EllipticCurvePublicKey,
    issuer: x509.Name,
    issuer_key: ec.EllipticCurvePrivateKey,
    *,
    authority: bool,
) -> x509.Certificate:
    now = datetime.datetime.now(datetime.UTC)
    builder = (
        x509.CertificateBuilder()
        .subject_name(_name(common_name))
        .issuer_name(issuer)
        .public_key(public_key)
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=VALID_DAYS))
        .add_extension(x509.BasicConstraints(ca=authority, path_length=None), critical=True)
    )
    if not authority:
        names = [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]
        builder = builder.add_extension(x509.SubjectAlternativeName(names), critical=False)
    return builder.sign(issuer_key, hashes.SHA256())


def _pem(certificate: x509.Certificate) -> bytes:
    return certificate.public_bytes(serialization.Encoding.PEM)


def write_trial_certificates(folder: Path, names: list[str]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    authority_key = ec.generate_private_key(ec.SECP256R1())
    authority_name = _name("railobs trial CA")
    authority = _certificate(
        "railobs trial CA",
        authority_key.public_key(),
        authority_name,
        authority_key,
        authority=True,
    )
    (folder / "ca.pem").write_bytes(_pem(authority))
    for name in names:
        key = ec.generate_private_key(ec.SECP256R1())
        certificate = _certificate(
            name, key.public_key(), authority_name, authority_key, authority=False
        )
        (folder / f"{name}.pem").write_bytes(_pem(certificate))
        key_path = folder / f"{name}.key"
        key_path.touch(mode=0o600)
        key_path.write_bytes(
            key.private_bytes(
                serialization.Encoding.PEM,
                serialization.PrivateFormat.PKCS8,
                serialization.NoEncryption(),
            )
        )


def main(argv: list[str]) -> int:
    if not argv or argv[0].startswith("-"):
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    write_trial_certificates(Path(argv[0]), argv[1:] or ["gateway", "monitor"])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
