"""ROS domains of their own: for `./mde demo`, the benchmarks and every graph test module.

Two graphs on one ROS_DOMAIN_ID share every name: a demo next to a running `./mde up` (or a second
demo, or a second test run) would send its resets and skills to the other graph's arm. Whoever
needs a graph of its own therefore claims a domain that nothing on this machine uses:

- *in use* is read from the kernel, not from discovery: a DDS participant on domain d binds UDP
  ports 7400 + 250 d + 10 + 2 p and + 11 + 2 p (participant p; + 0 and + 1 as well where it listens
  for multicast), so a domain is in use exactly while some process holds a socket on one of its
  250 ports. A killed process's sockets close with it; a busy one's stay. Reading /proc/net/udp
  takes a millisecond, where listening for discovery announcements needs seconds (Fast DDS
  announces a participant every 3 s) and still misses a participant that has not announced yet.
- *claimed* is an advisory lock (flock) on a file per domain, held for the life of the claim: two
  processes that look at the same free domain at once do not both take it, and the lock goes with
  the process that held it, however it ended.

Candidates keep Fast DDS's ports below Linux's ephemeral range (32768 and up) and away from 0 (a
user's default): the demo and the benchmarks take 90-101 and 215-232, the test suite 20-89.
Where discovery reaches other hosts (ROS_AUTOMATIC_DISCOVERY_RANGE other than LOCALHOST), the
demo also listens for nodes on the domain, since another host's ports are not in this kernel.
"""
from __future__ import annotations

import dataclasses
import errno
import fcntl
import os
import pathlib
import tempfile
import time

CANDIDATES = list(range(90, 102)) + list(range(215, 233))
TEST_CANDIDATES = list(range(20, 90))

RTPS_PORT_BASE, RTPS_DOMAIN_GAIN = 7400, 250


class NoFreeDomain(RuntimeError):
    """Every candidate domain is claimed or has participants on it."""


def domain_ports(domain: int) -> range:
    """The UDP ports a DDS participant on `domain` may bind (RTPS's default port mapping)."""
    base = RTPS_PORT_BASE + RTPS_DOMAIN_GAIN * domain
    return range(base, base + RTPS_DOMAIN_GAIN)


def _bound_udp_ports() -> dict[int, set[str]]:
    """Every UDP port bound on this machine (this network namespace) -> the sockets' inodes."""
    ports: dict[int, set[str]] = {}
    for table in ('/proc/net/udp', '/proc/net/udp6'):
        try:
            lines = pathlib.Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) > 9:
                ports.setdefault(int(fields[1].rsplit(':', 1)[1], 16), set()).add(fields[9])
    return ports


def participants_on(domain: int) -> list[int]:
    """The ports of `domain` that some process on this machine holds (empty: nothing is on it)."""
    ports = domain_ports(domain)
    return sorted(p for p in _bound_udp_ports() if p in ports)


def holders(domain: int) -> list[str]:
    """'pid (command)' of each process that holds a socket on one of `domain`'s ports: what to
    name when a domain that should be empty is not."""
    inodes = {i for p, s in _bound_udp_ports().items() if p in domain_ports(domain) for i in s}
    found = []
    for proc in pathlib.Path('/proc').iterdir():
        if not proc.name.isdigit():
            continue
        if any(f'socket:[{i}]' in _fd_links(proc) for i in inodes):
            try:
                cmd = (proc / 'cmdline').read_bytes().replace(b'\0', b' ').decode(errors='replace').strip()
            except OSError:
                cmd = '?'
            found.append(f'{proc.name} ({cmd[:120]})')
    return found


def _fd_links(proc: pathlib.Path) -> set[str]:
    """What a process's open files are; an fd closed while it is read (a busy process) is skipped."""
    links: set[str] = set()
    try:
        fds = list((proc / 'fd').iterdir())
    except OSError:   # gone meanwhile, or not ours to read
        return links
    for fd in fds:
        try:
            links.add(os.readlink(fd))
        except OSError:
            continue
    return links


def _lock_dir() -> pathlib.Path:
    d = pathlib.Path(os.environ.get('MDE_DOMAIN_LOCK_DIR') or pathlib.Path(tempfile.gettempdir()) / 'mde-ros-domains')
    d.mkdir(parents=True, exist_ok=True)
    try:
        d.chmod(0o1777)   # one directory for every user of the machine, as /tmp is
    except OSError:
        pass
    return d


@dataclasses.dataclass
class DomainClaim:
    """A domain this process has to itself until release() (or its exit)."""
    domain: int
    _fd: int | None = dataclasses.field(default=None, repr=False)

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)   # closing the file drops the lock
            self._fd = None

    def __enter__(self) -> DomainClaim:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def try_claim(domain: int) -> DomainClaim | None:
    """The domain's lock, if no one holds it and no participant is on the domain; else None."""
    path = _lock_dir() / f'domain-{domain}.lock'
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        os.close(fd)
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
            return None
        raise
    if participants_on(domain):   # taken by something that does not lock (a user's graph, a leftover)
        os.close(fd)
        return None
    os.ftruncate(fd, 0)
    os.write(fd, f'{os.getpid()}\n'.encode())   # who holds it, for a person looking
    return DomainClaim(domain, fd)


def claim_free_domain(candidates: list[int], *, start: int | None = None,
                      listen_s: float | None = None) -> DomainClaim:
    """A claim on the first free candidate, starting from a pid-derived one (two processes started
    together rarely look at the same id first). `listen_s`: also listen that long for nodes on
    the domain through discovery (for graphs that reach other hosts)."""
    first = (os.getpid() if start is None else start) % len(candidates)
    for domain in candidates[first:] + candidates[:first]:
        claim = try_claim(domain)
        if claim is None:
            continue
        if listen_s and domain_in_use(domain, listen_s=listen_s):
            claim.release()
            continue
        return claim
    raise NoFreeDomain(f'every ROS domain among {candidates[0]}-{candidates[-1]} is claimed or has nodes on it')


def wait_until_empty(domain: int, *, timeout: float) -> list[int]:
    """Wait until no participant is on `domain` (the ports are free); returns the ports still held
    after `timeout` (empty: the domain is empty)."""
    deadline = time.monotonic() + timeout
    while (held := participants_on(domain)) and time.monotonic() < deadline:
        time.sleep(0.05)
    return held


# --- discovery, for graphs that reach other hosts -------------------------------------------------
_PROBES: dict[int, tuple] = {}   # domain -> (context, node), kept until close_probes()


def _probe(domain: int):
    """One probe node per domain. A probe shut down and made again at once on the same domain did
    not see the nodes the first one saw within seconds (Fast DDS, seen in 1 of 2 tries); one that
    stays keeps what discovery found."""
    if domain not in _PROBES:
        import atexit

        import rclpy
        from rclpy.context import Context
        context = Context()
        rclpy.init(context=context, domain_id=domain,
                   args=['--ros-args', '--disable-rosout-logs', '--log-level', 'error'])
        node = rclpy.create_node('mde_domain_probe', context=context, enable_rosout=False,
                                 start_parameter_services=False)
        _PROBES[domain] = (context, node)
        if len(_PROBES) == 1:
            atexit.register(close_probes)
    return _PROBES[domain][1]


def close_probes() -> None:
    import rclpy
    while _PROBES:
        _, (context, node) = _PROBES.popitem()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        context.destroy()


def domain_in_use(domain: int, *, listen_s: float = 4.0) -> bool:
    """Whether any other ROS node answers discovery on `domain` within `listen_s`. Probe nodes
    (ours and other demos') do not count. Fast DDS announces a participant in a burst at its start
    and then every 3 s: a probe that misses the burst sees it only at the next announcement, so it
    listens for longer than that (1.5 s missed a running node in CI)."""
    node = _probe(domain)
    deadline = time.monotonic() + listen_s
    while True:
        if [n for n, _ in node.get_node_names_and_namespaces() if n != 'mde_domain_probe']:
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.05)


# --- a domain for this process: the demo, the benchmarks -----------------------------------------
_HELD: list[DomainClaim] = []   # claims this process keeps for its life


def own_domain(candidates: list[int] | None = None, *, start: int | None = None) -> int:
    """A free domain among the candidates, claimed for the rest of this process's life."""
    candidates = CANDIDATES if candidates is None else candidates
    reaches_other_hosts = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET') != 'LOCALHOST'
    try:
        claim = claim_free_domain(candidates, start=start, listen_s=4.0 if reaches_other_hosts else None)
    except NoFreeDomain:
        raise RuntimeError(f'every ROS domain the demo may use ({candidates[0]}-{candidates[-1]}) has nodes on it '
                           f'or is claimed by another demo; choose one with --domain N') from None
    finally:
        close_probes()   # no probe outlives the choice (a lingering one stayed on the chosen domain)
    _HELD.append(claim)
    return claim.domain


def use_demo_domain(requested: int | None, out=print) -> int:
    """Set ROS_DOMAIN_ID for the demo and the nodes it starts (before rclpy is initialised) and
    say which it is."""
    if requested is not None:
        domain, why = requested, 'as asked'
    else:
        domain, why = own_domain(), 'a domain of its own; --domain N chooses one'
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    out(f'[demo] on ROS_DOMAIN_ID={domain} ({why}), discovery '
        f'{os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")}', flush=True)
    return domain
