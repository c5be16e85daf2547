"""HOST:PORT and udp://HOST:PORT, parsed and checked in one place for every flag that takes one.

It lives in the link (not in spider/cli/) because the link's own ``StationRobot`` parses its
``udp://`` URL too, and the link may not import the CLI; the CLI's ``--bind`` and ``--backend``
flags and the station use the same functions, so every address gets the same checks and messages.

Checks, before anything starts: the port is a number in range (0 means "any free port" where we
listen, and is refused where we connect); the host is a literal IP address or a name that
resolves. A dotted-number host that is not an IPv4 address (``999.1.1.1``) and a name under the
reserved ``.invalid`` top-level domain are refused without a DNS query (RFC 6761 asks resolvers
to answer ``.invalid`` negatively at once). ``check_bindable`` binds and closes a probe socket, so
a port in use (EADDRINUSE) or an address not on this machine (EADDRNOTAVAIL) is one clear error
before the robot opens. Errors are ``AddressError`` (a ConfigError) naming the text given.
"""

from __future__ import annotations

import errno
import ipaddress
import re
import socket

from spider.errors import ConfigError

_DOTTED = re.compile(r"^[0-9.]+$")
RESERVED_TLDS = ("invalid",)  # RFC 6761 section 6.4: never resolves


class AddressError(ConfigError):
    """A HOST:PORT or udp://HOST:PORT that cannot be used; the message names the text given."""


def check_host(host: str, text: str) -> str:
    """``host`` if it is an IP address or a name that resolves; AddressError otherwise."""
    try:
        ipaddress.ip_address(host)
        return host
    except ValueError:
        pass
    if _DOTTED.match(host):
        raise AddressError(f"'{text}': {host} is not an IPv4 address (four numbers 0-255)")
    if host.rstrip(".").rsplit(".", 1)[-1].lower() in RESERVED_TLDS:
        raise AddressError(f"'{text}': host {host} does not resolve (.invalid is a reserved domain)")
    try:
        socket.getaddrinfo(host, None)
    except (socket.gaierror, UnicodeError) as exc:
        raise AddressError(f"'{text}': host {host} does not resolve ({getattr(exc, 'strerror', None) or exc})") from None
    return host


def parse_host_port(text: str, *, default_host: str | None = None, listen: bool = True,
                    label: str | None = None) -> tuple[str, int]:
    """'HOST:PORT', '[IPV6]:PORT' or ':PORT' (then ``default_host``) -> (host, port).

    listen: True for an address we bind (port 0 = any free port), False for one we send to (1-65535).
    label: the text the messages quote (default ``text``).
    """
    label = text if label is None else label
    host, sep, port_text = text.rpartition(":")
    if not sep or not port_text:
        raise AddressError(f"expected HOST:PORT, got '{label}'")
    if not port_text.isdigit():
        raise AddressError(f"'{label}': port '{port_text}' is not a number")
    port, low = int(port_text), 0 if listen else 1
    if not low <= port <= 65535:
        raise AddressError(f"'{label}': port {port} is out of range ({low}-65535)")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not host:
        if default_host is None:
            raise AddressError(f"'{label}': no host before the port")
        host = default_host
    return check_host(host, label), port


def parse_udp_url(url: str) -> tuple[str, int]:
    """'udp://HOST:PORT' (the link backend) -> (host, port 1-65535); AddressError otherwise."""
    if not url.startswith("udp://") or "/" in url[len("udp://"):]:
        raise AddressError(f"link backend must look like udp://HOST:PORT, got '{url}'")
    return parse_host_port(url[len("udp://"):], listen=False, label=url)


def check_bindable(host: str, port: int, kind: int = socket.SOCK_STREAM, *, reuse_address: bool = False,
                   flag: str = "") -> None:
    """Bind a probe socket to (host, port) and close it: AddressError when this machine cannot listen there.

    ``reuse_address`` as the real server sets it (SO_REUSEADDR: a port in TIME_WAIT is free, one being
    listened on is not). ``flag``: the option named in the message, as argparse names it ("argument
    --bind: ..."). The real bind follows at once; another program can still take the port between."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    where = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
    where = f"argument {flag}: '{where}'" if flag else f"'{where}'"
    with socket.socket(family, kind) as probe:
        if reuse_address:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise AddressError(f"{where}: port {port} is in use on {host} (another station or server?); "
                                   "choose another port, or 0 for any free one") from None
            if exc.errno == errno.EADDRNOTAVAIL:
                raise AddressError(f"{where}: {host} is not an address of this machine; "
                                   "give one of its own (127.0.0.1, 0.0.0.0 for all)") from None
            if exc.errno == errno.EACCES:
                raise AddressError(f"{where}: no permission to listen on port {port} (ports below 1024 need root)") from None
            raise AddressError(f"{where}: cannot listen there ({exc.strerror})") from None
