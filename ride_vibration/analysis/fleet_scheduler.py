"""
The ``--scheduler`` of ``fleet``: which addresses are taken, and a bounded first contact.

Only ``tcp://host[:port]`` (``host:port`` alone means tcp, as for Dask; port 8786 by
default): what ``dask scheduler`` listens on unless told otherwise. ``tls://`` and
``wss://`` need certificates and keys (a ``distributed.Security``) that this command does
not take; ``ucx://`` needs UCX-Py, which is not installed; ``ws://`` needs the scheduler
started with ``--protocol ws`` and is not tested here; ``inproc://`` exists only inside one
process. Each is refused in one line naming the schemes taken.

Dask's own connect waits for the peer's handshake without a deadline (a peer that accepts
and stays silent hangs the client) and allocates whatever length the peer's first 8 bytes
announce (a peer answering junk asks for exabytes). :func:`probe_scheduler` therefore reads
the handshake itself first, under one deadline and at most ``MAX_HANDSHAKE_BYTES``, and
decodes it with Dask's own protocol: only a peer that answered as a Dask scheduler is then
handed to ``distributed.Client``.
"""

from __future__ import annotations

import socket
import struct
import time
import urllib.parse

from ride_vibration.errors import RideVibrationError

#: The scheme taken, and the port Dask's scheduler listens on by default.
SCHEMES = ('tcp',)
DEFAULT_PORT = 8786
#: A Dask handshake (compression, Python and pickle versions) is about 200 bytes.
MAX_HANDSHAKE_BYTES = 65536
_WHY_NOT = {
    'tls': 'needs certificates and keys (a distributed.Security), which fleet does not take',
    'wss': 'needs certificates and keys (a distributed.Security), which fleet does not take',
    'ucx': 'needs UCX-Py, which is not installed',
    'ws': 'is not supported (start the scheduler on tcp://, its default)',
    'inproc': 'exists only inside one process',
}


def parse_scheduler(text: str) -> tuple[str, int]:
    """
    Return (host, port) of a ``tcp://host[:port]`` or ``host:port`` address.

    Raises :class:`RideVibrationError` naming the schemes taken for any other scheme, and
    for an address without a host or with a port outside 1-65535.
    """
    address = text.strip()
    if not address:
        raise RideVibrationError("must name a scheduler, e.g. tcp://host:8786, got ''")
    scheme = address.split('://', 1)[0].lower() if '://' in address else 'tcp'
    if scheme not in SCHEMES:
        why = _WHY_NOT.get(scheme, 'is not a Dask scheme fleet takes')
        raise RideVibrationError(f'{text[:80]!r}: the scheme {scheme}:// {why}; fleet takes '
                                 + ', '.join(f'{s}://' for s in SCHEMES))
    try:
        parts = urllib.parse.urlsplit(address if '://' in address else f'tcp://{address}')
        host, port = parts.hostname, parts.port
    except ValueError as err:
        raise RideVibrationError(f'{text[:80]!r}: not a tcp://host:port address ({err})'
                                 ) from None
    if not host or parts.path not in ('', '/') or parts.query or parts.fragment:
        raise RideVibrationError(f'{text[:80]!r}: not a tcp://host:port address')
    if port == 0:
        raise RideVibrationError(f'{text[:80]!r}: the port must be within 1-65535')
    return host, port or DEFAULT_PORT


def scheduler_url(host: str, port: int) -> str:
    """Return the ``tcp://`` address Dask is given (IPv6 hosts in brackets)."""
    return f'tcp://[{host}]:{port}' if ':' in host else f'tcp://{host}:{port}'


def probe_scheduler(host: str, port: int, timeout_s: float) -> None:
    """
    Connect and read the peer's Dask handshake within ``timeout_s``; raise one line if not.

    Refused, unreachable, silent, closed early, or an answer that is not a Dask handshake:
    :class:`RideVibrationError` naming the address, what happened and the timeout.
    """
    where = scheduler_url(host, port)
    deadline = time.monotonic() + timeout_s
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            header = _read(sock, 8, deadline)
            (size,) = struct.unpack('<Q', header)
            if size > MAX_HANDSHAKE_BYTES:
                raise _NotDask(f'its first message announces {size} bytes (a Dask handshake '
                               f'has at most {MAX_HANDSHAKE_BYTES})')
            handshake = _decode(_read(sock, size, deadline), sock, deadline)
    except TimeoutError:
        raise RideVibrationError(f'--scheduler {where}: no answer from a Dask scheduler '
                                 f'within --timeout {timeout_s:g} s') from None
    except _NotDask as err:
        raise RideVibrationError(f'--scheduler {where}: not a Dask scheduler: {err}') from None
    except OSError as err:
        raise RideVibrationError(f'--scheduler {where}: cannot connect '
                                 f'({err.strerror or err})') from None
    if not (isinstance(handshake, dict) and 'compression' in handshake
            and 'pickle-protocol' in handshake):
        raise RideVibrationError(f'--scheduler {where}: not a Dask scheduler: its first '
                                 'message is not a Dask handshake')


class _NotDask(Exception):
    """The peer's first bytes are not a Dask handshake."""


def _read(sock: socket.socket, size: int, deadline: float) -> bytes:
    """Return exactly ``size`` bytes, before ``deadline`` (TimeoutError) or _NotDask on EOF."""
    chunks, left = [], size
    while left:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise TimeoutError
        sock.settimeout(remaining)
        chunk = sock.recv(min(left, MAX_HANDSHAKE_BYTES))
        if not chunk:
            raise _NotDask('it closed the connection before its handshake was complete')
        chunks.append(chunk)
        left -= len(chunk)
    return b''.join(chunks)


def _decode(body: bytes, sock: socket.socket, deadline: float):
    """Decode the handshake's frames with Dask's protocol; _NotDask if they do not decode."""
    from distributed.protocol import loads
    from distributed.protocol.utils import unpack_frames

    try:
        frames, buffers = unpack_frames(body, partial=True)
        if sum(buffers) > MAX_HANDSHAKE_BYTES:
            raise _NotDask(f'its handshake announces {sum(buffers)} more bytes')
        frames += [_read(sock, n, deadline) for n in buffers]
        return loads(frames, deserialize=False)
    except (_NotDask, TimeoutError):
        raise
    except Exception as err:  # noqa: BLE001 (any decoding failure means: not Dask)
        why = ' '.join(f'{type(err).__name__}: {err}'.split())[:100]
        raise _NotDask(f'its first message does not decode ({why})') from None
