"""What ``dronerange serve`` starts with, and the checks made before any file is written.

:class:`ServiceSettings` validates every number; :func:`check_log_path` and
:func:`check_token_file` look at the file system without changing it, so a bad
option or an unusable path is refused before the log, the token or the socket
exists. :func:`resolve_token` then reads or creates the token.
"""

from __future__ import annotations

import ipaddress
import math
import os
import re
import secrets
import stat
from dataclasses import dataclass
from pathlib import Path

from dronerange import constants as k
from dronerange.errors import DroneRangeError, ParameterError, ServiceError, check_seed
from dronerange.maps import fingerprint, parse_spec
from dronerange.strategies import StrategyParams

TOKEN_ENV = "DRONERANGE_TOKEN"
STATE_DIR_ENV = "DRONERANGE_STATE_DIR"
# A measured edge energy above K x the prior's upper bound for that edge is refused. The
# paper's physics stays below 1.6 x that bound at any payload and wind, so 4 leaves room
# for noise and for a drone that is worse than the model without admitting nonsense.
DEFAULT_MAX_ENERGY_FACTOR = 4.0
LOG_LEVELS = ("critical", "error", "warning", "info", "debug", "trace")
DEFAULT_REQUEST_TIMEOUT_S = 10.0
PG_SCHEMES = ("postgresql", "postgres")
BASE_NAME = re.compile(r"[A-Za-z0-9_-]{1,40}")
DEFAULT_WRITE_TIMEOUT_S = 5.0
# A flight is overdue after its planned duration (every edge against the strongest
# headwind) times 1 + FLIGHT_MARGIN, plus FLIGHT_GRACE_S for take-off, landing and queues.
DEFAULT_FLIGHT_MARGIN = 0.5
DEFAULT_FLIGHT_GRACE_S = 300.0


@dataclass(frozen=True)
class ServiceSettings:
    """Everything ``dronerange serve`` is started with (checked on construction)."""

    map_spec: str
    db_path: Path | None = None
    strategy: str = "frontier"
    belief: str = "paper"
    phi: float = k.PHI
    alpha: float = k.ALPHA
    beta: float = k.BETA
    seed: int = 0
    budget_j: float | None = None
    private_reads: bool = False
    max_body_bytes: int = 1 << 20
    max_energy_factor: float = DEFAULT_MAX_ENERGY_FACTOR
    db_url: str | None = None  # a postgresql:// log (several bases); else db_path's SQLite
    base: str | None = None  # this base's name among the log's bases
    base_node: int | None = None  # the node it stands at (default: the map's base)
    write_timeout_s: float = DEFAULT_WRITE_TIMEOUT_S
    flight_margin: float = DEFAULT_FLIGHT_MARGIN
    flight_grace_s: float = DEFAULT_FLIGHT_GRACE_S
    engine: str | None = None  # the request engine (dronerange.engines); None: the default

    def __post_init__(self) -> None:
        from dronerange.belief import belief_class
        from dronerange.engines import resolve_engine

        check_base(self)

        resolve_engine(self.engine)  # an unknown or uninstalled engine: one line, no log
        StrategyParams(phi=self.phi, alpha=self.alpha, beta=self.beta)
        belief_class(self.belief)  # an unknown name is one line before the log is opened
        if self.budget_j is not None and not (math.isfinite(self.budget_j)
                                              and self.budget_j > 0):
            raise ParameterError(f"budget_j must be a positive number, got {self.budget_j}")
        if self.max_body_bytes < 1024:
            raise ParameterError("the body size limit must be at least 1024 bytes")
        check_seed(self.seed)
        if not (math.isfinite(self.max_energy_factor) and self.max_energy_factor >= 1):
            raise ParameterError(f"max_energy_factor must be a number >= 1, got "
                                 f"{self.max_energy_factor}")
        if not (math.isfinite(self.write_timeout_s) and self.write_timeout_s > 0):
            raise ParameterError(f"write_timeout_s must be a positive number of seconds, got "
                                 f"{self.write_timeout_s}")
        for name, value in (("flight_margin", self.flight_margin),
                            ("flight_grace_s", self.flight_grace_s)):
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(f"{name} must be a number >= 0, got {value}")

    def resolved_db(self) -> Path:
        """The log's path: ``db_path``, else ``$DRONERANGE_STATE_DIR`` or ``./state``."""
        if self.db_path is not None:
            return self.db_path
        folder = Path(os.environ.get(STATE_DIR_ENV, "state"))
        return folder / f"service-{fingerprint(self.map_spec)}.sqlite3"

    def log_anchor(self) -> Path:
        """The path whose folder holds the token: the SQLite log, or ``state/postgresql``.

        For a PostgreSQL log the folder is ``$DRONERANGE_STATE_DIR`` (else ``./state``).
        """
        if self.db_url is None:
            return self.resolved_db()
        return Path(os.environ.get(STATE_DIR_ENV, "state")) / "postgresql"


def check_base(settings: ServiceSettings) -> None:
    """``base``/``base_node`` name a base of a PostgreSQL log (docs/service.md)."""
    if settings.db_url is not None and settings.db_path is not None:
        raise ParameterError("give the log as a path or as a postgresql:// URL, not both")
    if settings.db_url is not None and settings.db_url.partition("://")[0] not in PG_SCHEMES:
        raise ParameterError(f"a shared log is a postgresql://USER@HOST:PORT/DB URL, got "
                             f"{settings.db_url!r}")
    if settings.db_url is None and (settings.base is not None or settings.base_node is not None):
        raise ParameterError("base and base_node need a shared log: db_url "
                             "postgresql://USER@HOST:PORT/DB (an SQLite log serves one base)")
    if settings.base is not None and not BASE_NAME.fullmatch(settings.base):
        raise ParameterError(f"base must be 1-40 letters, digits, '-' or '_', got "
                             f"{settings.base!r}")
    if settings.base_node is not None and settings.base_node < 0:
        raise ParameterError(f"base_node must be a node id >= 0, got {settings.base_node}")


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an interface to bind) is a loopback name or address."""
    if host.strip("[]") == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def check_listen(host: str, port: int, log_level: str, request_timeout_s: float) -> None:
    """The interface options: a port number, a uvicorn log level, a positive timeout."""
    if not 1 <= port <= 65535:
        raise ParameterError(f"port must be in 1..65535, got {port}")
    if log_level.lower() not in LOG_LEVELS:
        raise ParameterError(f"log_level must be one of {', '.join(LOG_LEVELS)}, "
                             f"got {log_level!r}")
    if not (math.isfinite(request_timeout_s) and request_timeout_s > 0):
        raise ParameterError(f"request_timeout_s must be a positive number of seconds, got "
                             f"{request_timeout_s}")
    if not host:
        raise ParameterError("host must name an interface, e.g. 127.0.0.1")


def check_db_location(db: Path, spec: str) -> None:
    """Refuse a log inside the folder of a map file the spec reads (read-only data)."""
    kind, params = parse_spec(spec)
    target = db.resolve().parent
    folders = [Path(v).resolve().parent for v in params.values()
               if isinstance(v, str) and v and Path(v).is_file()]
    if kind == "city":
        try:
            from dronerange.osm import resolve_data_dir

            folders.append(resolve_data_dir(params.get("data_dir") or None))
        except (ImportError, DroneRangeError):
            pass
    for data_dir in folders:
        if target == data_dir or data_dir in target.parents:
            raise ServiceError(
                f"the log {db} would be written inside the map data folder {data_dir}; "
                "choose a db_path outside it (the default is ./state/)")


def _nearest_existing(path: Path) -> Path:
    current = path
    while not current.exists() and current.parent != current:
        current = current.parent
    return current


def check_log_path(db: Path) -> None:
    """The log (and its ``-wal``/``-shm`` files beside it) can be opened for writing.

    Nothing is created: a file in the way of the folder, a log that is not a regular
    file or cannot be written, and a folder that cannot be written are refused here.
    """
    if db.exists() or db.is_symlink():
        if not db.is_file():
            raise ServiceError(f"the log {db} is not a regular file; choose another db_path")
        if not os.access(db, os.R_OK | os.W_OK):
            raise ServiceError(f"the log {db} is read-only; make it writable (chmod 600) "
                               "or choose another db_path")
    folder = db.parent
    anchor = _nearest_existing(folder)
    if not anchor.is_dir():
        raise ServiceError(f"db {db}: {anchor} is a file, not a folder; choose another db_path")
    if not os.access(anchor, os.W_OK | os.X_OK):
        raise ServiceError(f"db {db}: the folder {anchor} is not writable (the log, its "
                           "WAL and the token go there); choose another db_path")


def _check_token_path(path: Path) -> bool:
    """Whether a token file exists at ``path``; raise if it cannot be used."""
    try:
        info = path.lstat()
    except FileNotFoundError:
        return False
    except OSError as exc:
        raise ServiceError(f"cannot read the token file {path} ({exc.strerror})") from None
    if stat.S_ISLNK(info.st_mode):
        raise ServiceError(f"the token file {path} is a symbolic link; replace it by the file "
                           "itself (or delete it to generate a new token)")
    if stat.S_ISDIR(info.st_mode):
        raise ServiceError(f"the token path {path} is a folder; remove it to generate a token "
                           "there, or pass token or $DRONERANGE_TOKEN")
    if not stat.S_ISREG(info.st_mode):
        raise ServiceError(f"the token file {path} is not a regular file")
    if info.st_uid != os.geteuid():
        raise ServiceError(f"the token file {path} belongs to uid {info.st_uid}, not to the "
                           f"user running the server (uid {os.geteuid()}); refusing it")
    if info.st_mode & 0o077:
        raise ServiceError(f"{path} is readable by other users; chmod 600 it (or delete "
                           "it to generate a new token)")
    if not os.access(path, os.R_OK):
        raise ServiceError(f"cannot read the token file {path}; chmod 600 it")
    return True


def check_token_file(explicit: str | None, db: Path) -> None:
    """Check the token source before anything is written (the file is read later)."""
    if explicit is not None and not explicit.strip():
        raise ParameterError("token must not be empty")
    if explicit or os.environ.get(TOKEN_ENV):
        return
    _check_token_path(db.parent / "token")


def resolve_token(explicit: str | None, db: Path) -> tuple[str, str]:
    """The bearer token and where it came from: ``--token``, the environment, or a file.

    A token generated on first start is stored next to the log (mode 0600) and
    reused on later starts; the caller prints it once, when ``source`` is
    ``"generated"``. A token file must be a regular file owned by the user running
    the server and readable by no one else.
    """
    if explicit:
        return explicit, "option"
    env = os.environ.get(TOKEN_ENV)
    if env:
        return env, "environment"
    path = db.parent / "token"
    if _check_token_path(path):
        try:
            fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
            with os.fdopen(fd) as fh:
                token = fh.read().strip()
        except (OSError, UnicodeDecodeError) as exc:
            raise ServiceError(f"cannot read the token file {path} ({exc})") from None
        if not token:
            raise ServiceError(f"{path} is empty; delete it to generate a new token")
        return token, "file"
    try:
        path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        token = secrets.token_urlsafe(32)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
        with os.fdopen(fd, "w") as fh:
            fh.write(token + "\n")
    except OSError as exc:
        raise ServiceError(f"cannot write the token file {path} ({exc.strerror})") from None
    return token, "generated"
