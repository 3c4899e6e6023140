"""`--scheduler`: a Dask scheduler's address, checked before anything is written."""

import argparse
import sys

from .base import UsageError, positive_float


def scheduler_option(p) -> None:
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        type=scheduler_address,
        default=None,
        help="run the cases on the Dask cluster of this scheduler "
        "(e.g. tcp://10.0.0.5:8786, as `dask scheduler` prints it); "
        "without it: --jobs local processes",
    )
    p.add_argument(
        "--startup-timeout",
        type=positive_float,
        default=60.0,
        help="with --scheduler: seconds to wait for a first worker (default 60)",
    )


def scheduler_address(text: str) -> str:
    import re

    t = text.strip()
    if not re.fullmatch(r"(tcp://[\w.\-\[\]:]+:\d+|inproc://\S+)", t) and not (
        re.fullmatch(r"[\w.\-]+:\d+", t)
    ):
        raise argparse.ArgumentTypeError(
            f"--scheduler = {text!r}: must be a Dask scheduler's TCP address such "
            "as tcp://host:8786 or host:8786 (other schemes are not supported, "
            "but inproc:// within one process)"
        )
    return t if "://" in t else f"tcp://{t}"


HANDSHAKE_TIMEOUT = 10.0
"""Seconds for a scheduler to accept the connection and greet (a Dask
scheduler sends its handshake at once)."""


def _probe_dask(address: str) -> None:
    """UsageError unless something at `address` answers like a Dask
    scheduler: connects and waits for its handshake, which names its
    `compression` settings (anything else would make the client wait
    forever)."""
    import socket

    host, port = address.removeprefix("tcp://").rsplit(":", 1)
    host = host.strip("[]")
    try:
        with socket.create_connection(
            (host, int(port)), timeout=HANDSHAKE_TIMEOUT
        ) as sock:
            sock.settimeout(HANDSHAKE_TIMEOUT)
            greeting = b""
            try:
                while len(greeting) < 4096 and b"compression" not in greeting:
                    chunk = sock.recv(4096)
                    if not chunk:
                        break
                    greeting += chunk
            except TimeoutError:
                if not greeting:
                    raise
    except TimeoutError:
        raise UsageError(
            f"--scheduler = {address!r}: no Dask handshake within "
            f"{HANDSHAKE_TIMEOUT:g} s (is it a Dask scheduler?)"
        ) from None
    except OSError as err:
        raise UsageError(
            f"--scheduler = {address!r}: cannot reach the Dask scheduler "
            f"({err.strerror or err})"
        ) from None
    if b"compression" not in greeting:
        raise UsageError(
            f"--scheduler = {address!r}: answers, but not as a Dask scheduler"
        )


def check_scheduler(address, startup_timeout: float = 60.0) -> None:
    """Connects once before anything is written: an unreachable scheduler,
    something that is not one, or one that has no worker within
    `startup_timeout` is a usage error (exit 2), not a study of failed
    cases."""
    if address is None:
        return
    if address.startswith("tcp://"):
        _probe_dask(address)
    from distributed import Client

    try:
        client = Client(address, timeout=HANDSHAKE_TIMEOUT, set_as_default=False)
    except Exception as err:
        msg = str(err).splitlines()[0][:160] if str(err) else type(err).__name__
        raise UsageError(
            f"--scheduler = {address!r}: cannot reach the Dask scheduler ({msg})"
        ) from None
    try:
        if not client.scheduler_info().get("workers"):
            print(
                f"ofnmpc: waiting up to {startup_timeout:g} s for a worker to join "
                f"{address} (`dask worker {address}`)",
                file=sys.stderr,
            )
            try:
                client.wait_for_workers(1, timeout=startup_timeout)
            except Exception:  # distributed's TimeoutError
                raise UsageError(
                    f"--scheduler = {address!r}: no worker joined within "
                    f"{startup_timeout:g} s (--startup-timeout)"
                ) from None
    finally:
        client.close()
