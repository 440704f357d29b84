"""Connecting ``nfsim run`` to a running Dask scheduler: the address, the client's TLS files, one-line errors.

A Dask scheduler runs whatever code a connecting client sends it, so a cluster reachable from a
network must speak TLS with certificates of its own CA (README, "On a Dask cluster"). Everything
that can be checked without the network (the address, which options go with which scheme, the
files and whether they load as a certificate, its key and a CA) is checked by
:meth:`Scheduler.parse` before a study writes anything; what the scheduler answers is turned into
one line by :meth:`Scheduler.connect`. Every refusal is a :class:`StudyError` that names the
option, the rule and the value, and says how to fix it.
"""

from __future__ import annotations

import ipaddress
import os
import re
import socket
import ssl
import warnings
from dataclasses import dataclass, field

from .._validate import NfsimTypeError, short_repr
from .storage import StudyError

__all__ = ["ClientTLS", "InsecureSchedulerWarning", "Scheduler", "is_loopback"]

SECURE_SCHEMES = ("tls", "wss")  # Dask's schemes that take a TLS context
PLAIN_SCHEMES = ("tcp", "ws")
_OPTIONS = {"ca_file": "--tls-ca-file", "cert": "--tls-cert", "key": "--tls-key"}
_DASK_CONFIG = {"ca_file": "distributed.comm.tls.ca-file", "cert": "distributed.comm.tls.client.cert",
                "key": "distributed.comm.tls.client.key"}
_FILES = "--tls-ca-file CA.pem --tls-cert CLIENT.pem --tls-key CLIENT.key (README, 'On a Dask cluster')"


class InsecureSchedulerWarning(UserWarning):
    """A study connects to a plain-TCP scheduler that is not on loopback: anyone who reaches it can run code."""


def is_loopback(host: str) -> bool:
    """Whether ``host`` names this machine only: ``localhost``, 127.0.0.0/8 or ::1 (also IPv4-mapped).

    Parameters
    ----------
    host : str
        A host name or an IP address, as in a Dask address (brackets around IPv6 are allowed).

    Returns
    -------
    bool
        True for loopback. Other names are not resolved: a name is trusted only if it is ``localhost``.
    """
    host = host.strip().strip("[]").rstrip(".").lower()
    if host == "localhost":
        return True
    try:
        ip = ipaddress.ip_address(host.split("%", 1)[0])  # drop an IPv6 zone index
    except ValueError:
        return False
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        ip = ip.ipv4_mapped
    return ip.is_loopback


@dataclass(frozen=True)
class ClientTLS:
    """The client's TLS files for a ``tls://`` scheduler (``nfsim run --tls-ca-file/--tls-cert/--tls-key``).

    Dask's TLS is mutual: the client checks the scheduler's certificate against ``ca_file`` and the
    scheduler checks the client's ``cert`` against its own CA (host names are not checked: the CA
    is the cluster's own).

    Parameters
    ----------
    ca_file : str or os.PathLike
        PEM file of the CA that signed the cluster's certificates.
    cert : str or os.PathLike
        PEM certificate of this client, signed by that CA.
    key : str or os.PathLike or None
        Its private key, unencrypted PEM; None when the key is appended to ``cert``.
    names : dict
        What the messages call each file (the command-line options by default).
    """

    ca_file: str
    cert: str
    key: str | None = None
    names: dict = field(default_factory=lambda: dict(_OPTIONS), compare=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("ca_file", "cert", "key"):
            value = getattr(self, name)
            if value is None and name == "key":
                continue
            if not isinstance(value, (str, os.PathLike)) or not os.fspath(value):
                raise NfsimTypeError(f"'{self.names[name]}' must be a path to a PEM file (got {short_repr(value)})")
            object.__setattr__(self, name, os.fspath(value))

    @classmethod
    def from_options(cls, ca_file=None, cert=None, key=None) -> ClientTLS | None:
        """The files given on the command line; None when none is given.

        Raises
        ------
        StudyError
            When some are given but not the CA and the certificate both (the key may sit in the cert file).
        """
        if ca_file is None and cert is None and key is None:
            return None
        missing = [_OPTIONS[n] for n, v in (("ca_file", ca_file), ("cert", cert)) if v is None]
        if missing:
            given = ", ".join(_OPTIONS[n] for n, v in (("ca_file", ca_file), ("cert", cert), ("key", key)) if v)
            raise StudyError(f"{given} given without {' and '.join(missing)}: TLS needs the cluster's CA file and "
                             "this client's certificate (and its key, unless it is in the cert file)")
        return cls(ca_file, cert, key)

    @classmethod
    def from_dask_config(cls) -> ClientTLS | None:
        """The client files of Dask's own configuration (``DASK_DISTRIBUTED__COMM__TLS__...``), if it sets them."""
        import dask
        import distributed  # noqa: F401  (loads distributed's defaults into dask.config)

        ca_file, cert, key = (dask.config.get(_DASK_CONFIG[n], None) for n in ("ca_file", "cert", "key"))
        if not ca_file or not cert:
            return None
        return cls(ca_file, cert, key or None, names=dict(_DASK_CONFIG))

    def check(self) -> None:
        """Read every file and load them as a CA, a certificate and its key, as the connection will.

        Raises
        ------
        StudyError
            Naming the option and the path: a file that cannot be read, is not PEM, or a key that
            does not match the certificate or is encrypted.
        """
        for name in ("ca_file", "cert", "key"):
            path = getattr(self, name)
            if path is None:
                continue
            try:
                with open(path, "rb") as f:
                    f.read(1)
            except OSError as exc:
                raise StudyError(f"{self.names[name]} {path}: cannot read it ({exc.strerror or exc}): "
                                 "give a readable PEM file") from None
        try:
            ctx = ssl.create_default_context(ssl.Purpose.SERVER_AUTH, cafile=self.ca_file)
        except ssl.SSLError as exc:
            raise StudyError(f"{self.names['ca_file']} {self.ca_file}: not a PEM CA certificate ({_ssl_reason(exc)}): "
                             "give the CA file that signed the cluster's certificates") from None

        def no_passphrase():
            # without this OpenSSL would prompt on the terminal; Dask cannot pass a passphrase anyway
            raise StudyError(f"{self.names['key']} {self.key or self.cert}: the key is encrypted with a passphrase: "
                             "Dask needs an unencrypted key (keep it private with chmod 600)")

        if self.key is None and not _holds_key(self.cert):
            raise StudyError(f"{self.names['cert']} {self.cert} holds no private key: give it with "
                             f"{self.names['key']} CLIENT.key")
        try:
            ctx.load_cert_chain(self.cert, self.key, password=no_passphrase)
        except ssl.SSLError as exc:
            what = (f"{self.names['cert']} {self.cert} and {self.names['key']} {self.key}" if self.key
                    else f"{self.names['cert']} {self.cert}")
            raise StudyError(f"{what}: cannot load a certificate and its private key ({_ssl_reason(exc)}): give "
                             f"this client's PEM certificate and the key it was made with") from None

    def security(self):
        """The ``distributed.security.Security`` for the client: these files, encryption required."""
        from distributed.security import Security

        return Security(tls_ca_file=self.ca_file, tls_client_cert=self.cert, tls_client_key=self.key,
                        require_encryption=True)


def _ssl_reason(exc: ssl.SSLError) -> str:
    text = f"{exc.library or 'SSL'}: {exc.reason}" if getattr(exc, "reason", None) else str(exc)
    return re.sub(r" \(_ssl\.c:\d+\)", "", text)


def _holds_key(path: str) -> bool:
    with open(path, "rb") as f:
        return b"PRIVATE KEY-----" in f.read(1 << 20)


@dataclass(frozen=True)
class Scheduler:
    """A checked address of a running Dask scheduler, and the TLS files to reach it with.

    Build it with :meth:`parse` (no network), then :meth:`connect`.
    """

    address: str
    scheme: str
    host: str
    port: int
    tls: ClientTLS | None = None

    @classmethod
    def parse(cls, address: str, tls: ClientTLS | None = None) -> Scheduler:
        """Check the address and the TLS files before anything is written or sent.

        Parameters
        ----------
        address : str
            ``tls://HOST:PORT`` (or ``tcp://HOST:PORT``, for a scheduler on loopback).
        tls : ClientTLS or None
            The client's files; for ``tls://`` without them, Dask's own configuration is used if it
            names a CA and a client certificate.

        Raises
        ------
        StudyError
            A malformed address, TLS files with a plain address, a TLS address without them, or
            files that do not load (:meth:`ClientTLS.check`).
        """
        from distributed.comm.addressing import get_address_host_port, parse_address

        if not isinstance(address, str) or not address.strip():
            raise StudyError(f"'--scheduler' must be an address like tls://HOST:8786 (got {short_repr(address)})")
        try:
            scheme, _ = parse_address(address)
            host, port = get_address_host_port(address, strict=True)
        except ValueError as exc:
            raise StudyError(f"'--scheduler' must be an address like tls://HOST:8786 (got {short_repr(address)}: "
                             f"{str(exc).splitlines()[0]})") from None
        if not host:
            raise StudyError(f"'--scheduler' must name the scheduler's host, as in tls://HOST:8786 "
                             f"(got {short_repr(address)})")
        if scheme in SECURE_SCHEMES:
            if tls is None:
                tls = ClientTLS.from_dask_config()
            if tls is None:
                raise StudyError(f"the scheduler address {address} is TLS but no TLS files are given: give {_FILES}")
            tls.check()
        elif tls is not None:
            raise StudyError(f"TLS files given but the scheduler address {address} is plain {scheme.upper()}: "
                             f"use tls://{host}:{port} (the scheduler started with --protocol tls), "
                             "or drop the --tls-* options")
        return cls(address, scheme, host, port, tls)

    @property
    def plain_remote(self) -> bool:
        """Plain TCP to a host other than this machine: any one who reaches it can run code on the cluster."""
        return self.scheme in PLAIN_SCHEMES and not is_loopback(self.host)

    def connect(self, timeout: str = "10s"):
        """Connect a ``distributed.Client``; warns (:class:`InsecureSchedulerWarning`) on plain TCP off loopback.

        Raises
        ------
        StudyError
            One line saying what the scheduler answered and the likely fix.
        """
        from dask.distributed import Client

        if self.plain_remote:
            warnings.warn(f"{self.address} is plain TCP off loopback: anyone who can reach it can run code on "
                          "the cluster; use TLS (README, 'On a Dask cluster')", InsecureSchedulerWarning, stacklevel=2)
        security = self.tls.security() if self.tls is not None else None
        try:
            return Client(self.address, timeout=timeout, security=security)
        except Exception as exc:  # whatever Dask raises, the user sees one line
            raise StudyError(self.explain(exc, timeout)) from None

    def explain(self, exc: BaseException, timeout: str = "10s") -> str:
        """The one-line message for an exception Dask raised while connecting."""
        chain = _chain(exc)
        text = " ".join(f"{type(e).__name__}: {e}" for e in chain)
        detail = _detail(chain)
        where = f"the Dask scheduler at {self.address}"
        refused = any(isinstance(e, ConnectionRefusedError) for e in chain) or "Connection refused" in text
        if not refused and "Timed out" in text:
            # on a loaded machine Dask's retries can run out before a refusal surfaces: ask the port once
            refused = _refuses(self.host, self.port)
        if refused:
            return (f"cannot reach {where} within {timeout} (connection refused: nothing listens on that port): "
                    "start the scheduler, or check the host and the port")
        secure = self.scheme in SECURE_SCHEMES
        if secure and self.tls is not None:
            ca, cert = (f"{self.tls.names[n]} {getattr(self.tls, n)}" for n in ("ca_file", "cert"))
            verify = next((e for e in chain if isinstance(e, ssl.SSLCertVerificationError)), None)
            if verify is not None or "CERTIFICATE_VERIFY_FAILED" in text:
                reason = getattr(verify, "verify_message", None) or detail
                return (f"{where} presented a certificate that fails against the CA in {ca} (certificate verify "
                        f"failed: {reason}): give the CA file that signed the cluster's certificates, or renew them "
                        "if they expired")
            if re.search(r"WRONG_VERSION_NUMBER|not idle|cannot convert to SSL|RECORD_LAYER|HTTP_REQUEST", text) or (
                    type(exc).__name__ == "FatalCommClosedError" and not str(exc)):
                return (f"{where} does not answer in TLS ({detail}): it probably runs plain TCP; start it with "
                        "--protocol tls and its --tls-* files")
            if re.search(r"ALERT|CERTIFICATE_REQUIRED|SSLEOFError|EOF occurred|reset by peer|Stream is closed", text):
                return (f"{where} refused the TLS handshake ({detail}): it probably does not accept the client "
                        f"certificate {cert} (signed by another CA, or expired); use one signed by the cluster's CA")
        elif re.search(r"CommClosedError|reset by peer|Stream is closed|EOF", text):
            return (f"{where} closed the connection ({detail}): it probably runs TLS; use tls://{self.host}:"
                    f"{self.port} with {_FILES}")
        if isinstance(exc, (OSError, TimeoutError)) and "Timed out" in str(exc):
            hint = "" if secure else f"; if it runs TLS, use tls://{self.host}:{self.port} and the --tls-* files"
            detail = "no answer" if "Timed out" in detail else detail  # Dask's own message repeats the address
            return f"cannot reach {where} within {timeout} ({detail}): check the host, the port and the firewall{hint}"
        return f"cannot connect to {where}: {detail}"


def _refuses(host: str, port: int) -> bool:
    """True if a plain TCP connection to host:port is refused (nothing listens there)."""
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=2.0):
            return False
    except ConnectionRefusedError:
        return True
    except (OSError, ValueError):
        return False


def _chain(exc: BaseException) -> list[BaseException]:
    """The exception and its causes and contexts, outermost first (each once)."""
    seen, out, todo = set(), [], [exc]
    while todo:
        e = todo.pop(0)
        if e is None or id(e) in seen:
            continue
        seen.add(id(e))
        out.append(e)
        todo += [e.__cause__, e.__context__]
    return out


def _detail(chain: list[BaseException]) -> str:
    """The innermost non-empty message, one line, without Dask's ``in <TLS ...>:`` prefix."""
    for e in reversed(chain):
        msg = re.sub(r"^in <[^>]*>:\s*", "", str(e).strip()).splitlines()
        if msg and msg[0] and msg[0] != "Stream is closed":
            first = msg[0] if re.match(r"^\w+(Error|Exception): ", msg[0]) else f"{type(e).__name__}: {msg[0]}"
            return re.sub(r" \(_ssl\.c:\d+\)", "", first)
    return type(chain[0]).__name__
