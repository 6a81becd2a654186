"""Where a batch runs: a local cluster of worker processes, or a farm's Dask scheduler, checked before
any Dask client code touches its address."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ...errors import BlendsynthError, UsageError

if TYPE_CHECKING:
    from distributed import Client, LocalCluster


#: Environment of the local cluster's worker processes. Dask's default also sets
#: MALLOC_TRIM_THRESHOLD_=65536, which fixes glibc's mmap threshold so every large
#: numpy temporary is mmapped and unmapped again, which doubles a recipe's time
#: (decision 018). One BLAS thread per worker: the workers are the parallelism.
WORKER_ENV = {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1, "OPENBLAS_NUM_THREADS": 1}


def local_cluster(workers: int) -> tuple[LocalCluster, str | None]:
    import logging

    import dask
    from distributed import LocalCluster

    import importlib.util

    dashboard = "127.0.0.1:0" if importlib.util.find_spec("bokeh") else None  # the dashboard needs bokeh
    with dask.config.set({"distributed.nanny.pre-spawn-environ": dict(WORKER_ENV)}):
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=dashboard,
            silence_logs=logging.CRITICAL,
        )  # failures are reported by us, in one line
    return cluster, (cluster.dashboard_link if dashboard else None)


#: A scheduler that does not take a TCP connection within this many seconds is not there.
SCHEDULER_CONNECT_SECONDS = 5.0
#: A Dask scheduler speaks first: its handshake frame arrives as soon as a connection
#: opens (measured: 8 bytes of length, 58, then the frame). A server silent this long
#: (an HTTP server waits for a request) is not a Dask scheduler.
SCHEDULER_GREETING_SECONDS = 3.0
#: The handshake frame is tens of bytes; a first "length" above this is another protocol
#: (an HTTP reply read as a length is exabytes: the allocation that used to fail).
GREETING_MAX_BYTES = 1 << 20
#: Schemes distributed speaks; only tcp:// is probed (tls:// waits for our hello); ucx:// and tls:// need
#: more than distributed itself (``_check_scheme_support``).
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")


def check_scheduler(address: str) -> str:
    """The scheduler address, refused in one line unless a Dask scheduler answers there (a malformed
    address is bad usage, ``UsageError``; a well-formed one where none answers, ``BlendsynthError``).

    ``tcp://HOST:PORT`` (or ``HOST:PORT``): connect, then read the scheduler's
    greeting and check it is Dask's protocol, before any Dask client code
    touches the socket (which would hang, or allocate what a foreign reply says).
    """
    import socket
    import struct

    text = address.strip()
    scheme, _, rest = text.rpartition("://")
    scheme = scheme or "tcp"
    host, _, port = rest.rpartition(":")
    if scheme not in SCHEDULER_SCHEMES or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UsageError(f"--scheduler {address}: not a scheduler address; give tcp://HOST:PORT (what `dask scheduler` prints)")
    _check_scheme_support(address, scheme)
    host = host.strip("[]")
    try:
        sock = socket.create_connection((host, int(port)), timeout=SCHEDULER_CONNECT_SECONDS)
    except socket.gaierror:
        raise BlendsynthError(f"--scheduler {address}: no such host {host!r}; check the address") from None
    except OSError as e:
        why = "does not answer" if isinstance(e, TimeoutError) else (e.strerror or str(e)).lower()
        raise BlendsynthError(f"--scheduler {address}: {why}; is the Dask scheduler running there?") from None
    try:
        if scheme == "tcp":
            sock.settimeout(SCHEDULER_GREETING_SECONDS)
            head = b""
            try:
                while len(head) < 8:
                    chunk = sock.recv(8 - len(head))
                    if not chunk:
                        break
                    head += chunk
            except OSError:
                pass
            if len(head) < 8 or not 0 < struct.unpack("<Q", head)[0] <= GREETING_MAX_BYTES:
                raise BlendsynthError(
                    f"--scheduler {address}: something answers there, but not a Dask scheduler; "
                    "check the port (`dask scheduler` prints its tcp:// address)"
                )
    finally:
        sock.close()
    return text if "://" in text else f"tcp://{text}"


def _check_scheme_support(address: str, scheme: str) -> None:
    """Refuse in one line a scheme this installation cannot speak (before any connection):
    ucx:// without distributed-ucxx (distributed's own UCX was removed), tls:// without the
    client's certificates in the Dask configuration (distributed would fail on a None context)."""
    import importlib.util

    if scheme == "ucx" and importlib.util.find_spec("distributed_ucxx") is None:
        raise BlendsynthError(
            f"--scheduler {address}: ucx:// needs the distributed-ucxx package, which is not installed "
            "(pip install distributed-ucxx-cu12, or -cu13 for CUDA 13); or give the scheduler's tcp:// address"
        )
    if scheme == "tls":
        import ssl

        from distributed.security import Security

        try:
            context = Security().get_connection_args("client")["ssl_context"]
        except (OSError, ssl.SSLError, ValueError) as e:
            raise BlendsynthError(
                f"--scheduler {address}: the Dask TLS configuration (distributed.comm.tls) cannot be loaded: {e}; check its files"
            ) from None
        if context is None:
            raise BlendsynthError(
                f"--scheduler {address}: tls:// needs the client's certificates in the Dask configuration "
                "(distributed.comm.tls.ca-file, .client.cert and .client.key, or DASK_DISTRIBUTED__COMM__TLS__CA_FILE ...); "
                "set them, or give the scheduler's tcp:// address"
            )


def connect(scheduler: str | None, cluster: LocalCluster | None) -> Client:
    """A client of the farm's scheduler (one line when it cannot connect) or of our own cluster."""
    from distributed import Client

    try:
        return Client(scheduler or cluster, timeout=f"{SCHEDULER_CONNECT_SECONDS:g}s")
    except Exception as e:  # OSError, TimeoutError, or what another scheme's comm raises (an SSL handshake refused)
        if not scheduler:
            raise  # our own local cluster: not an address to check
        why = " ".join(str(e).split()) or type(e).__name__
        raise BlendsynthError(f"--scheduler {scheduler}: the Dask client could not connect ({why}); is the scheduler running?") from None
