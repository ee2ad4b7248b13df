"""Every exception and warning class the library defines, in one place.

Errors on bad input subclass :class:`DroneRangeError` (a ``ValueError``, so older
``except ValueError`` code keeps working); every message says what to fix. The CLI turns
them into one ``error: ...`` line with exit status 2, the service into an HTTP 4xx.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import contextmanager


class DroneRangeError(ValueError):
    """Base of every error the library raises on bad input."""


class MapSpecError(DroneRangeError):
    """A map spec names an unknown kind or key, or a value out of range."""


class MapDataError(DroneRangeError):
    """A map file is missing, malformed, or leaves too few nodes after cleaning."""


class ConfigurationError(DroneRangeError):
    """A payload, wind speed or wind direction is NaN or outside the box."""


class ParameterError(DroneRangeError):
    """A strategy parameter (phi, alpha, beta, ...) is out of range."""


class UnknownNameError(DroneRangeError):
    """A strategy or belief name is not in its registry."""


class MeasurementError(DroneRangeError):
    """Measured energies a belief cannot learn.

    Their lengths differ, an edge id is out of range, or an energy is negative or not finite.
    """


class BeliefFileError(DroneRangeError):
    """A saved belief file cannot be read or belongs to another map."""


class StrategyConformanceError(DroneRangeError):
    """A strategy broke the contract checked by :func:`dronerange.conformance.check_strategy`."""


class DuplicateNameError(DroneRangeError):
    """A plug-in id is registered twice without ``replace=True``."""


class SweepError(DroneRangeError):
    """Some jobs of a sweep failed, or a results folder is unreadable (finished jobs are kept)."""


class EnergyModelError(DroneRangeError):
    """An energy model or model file that cannot be used (bad constants, bad JSON)."""


class DroneProfileError(DroneRangeError):
    """A drone profile that cannot fly (payload above its maximum, airspeed below the wind)."""


class FlightLogError(DroneRangeError):
    """A flight log that cannot be read; the message names the file and the row."""


class OutputPathError(DroneRangeError):
    """An output path a command cannot write: a folder in the way, a read-only folder."""


class ServiceError(DroneRangeError):
    """Bad service input or state; subclasses map to HTTP status codes."""

    status_code = 422


class NotFoundError(ServiceError):
    """A delivery (or other resource) the client names does not exist."""

    status_code = 404


class ConflictError(ServiceError):
    """The request conflicts with what the log already holds."""

    status_code = 409


class DuplicateReportError(ConflictError):
    """Another process committed a report for the same delivery first (a shared log)."""

    def __init__(self, delivery_id: int) -> None:
        super().__init__(f"delivery {delivery_id} already has a different telemetry report; "
                         "a report is final")
        self.delivery_id = delivery_id


class StorageError(ServiceError):
    """The log cannot be written now (disk full, read-only, locked); retry later."""

    status_code = 503


class ThrottledError(ServiceError):
    """Too many requests of a costly kind; ``retry_after_s`` says when to try again."""

    status_code = 429

    def __init__(self, message: str, *, retry_after_s: int) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s


class BudgetError(ParameterError):
    """A battery budget (``budget_j``, ``--budget-j``) that is not a positive, finite number."""


class EngineError(ParameterError):
    """An engine that does not exist, or the native engine where it is not installed."""


class UnreachableBudgetWarning(UserWarning):
    """A budget under which the base reaches no destination, even in calm air unloaded."""


class MapDataWarning(UserWarning):
    """Map data that was read, but not as it declares itself (a CRS that lat/lon disprove)."""


_NO_VALUE = object()


def describe_option(option: str | None, value: object) -> str:
    """How a message names a value: ``--strategy 'thompson:x=1'``, or the value alone.

    >>> describe_option("--strategy", "thompson:x=1"), describe_option(None, "paper:y")
    ("--strategy 'thompson:x=1'", "'paper:y'")
    """
    return f"{option} {value!r}" if option else repr(value)


def option_message(option: str, rule: str, value: object = _NO_VALUE) -> str:
    """The one wording of a bad option: the option as the user typed it, the rule, the value.

    ``option`` is the CLI spelling (``--seed``) in a command and the parameter's name
    (``seed``) in Python; ``rule`` says what would be right.

    >>> option_message("--seed", "must be >= 0", -1)
    '--seed must be >= 0, got -1'
    >>> option_message("max_wait_s", "must be >= 0")
    'max_wait_s must be >= 0'
    """
    text = f"{option} {rule}"
    return text if value is _NO_VALUE else f"{text}, got {value!r}"


SEED_RULE = "must be in [0, 2**63)"


def check_seed(seed: int, option: str = "seed") -> int:
    """``seed`` if it is a valid seed (``0 <= seed < 2**63``), else one line naming ``option``.

    >>> check_seed(-1, "--seed")
    Traceback (most recent call last):
    ...
    dronerange.errors.ParameterError: --seed must be in [0, 2**63), got -1
    """
    if not 0 <= seed < 2**63:
        raise ParameterError(option_message(option, SEED_RULE, seed))
    return seed


def as_typed_text(message: str, options: dict[str, str]) -> str:
    """``message`` with each parameter of ``options`` named by its option instead.

    A name is replaced where it is the message's subject (its first word), where its value
    follows it in parentheses (``drones (3)``), and a snake_case name (``base_node``)
    wherever it stands alone; elsewhere a plain word is prose ("one base", "port 5432
    failed" in a driver's message) and stays.

    >>> as_typed_text("base and base_node need db_url (one base)",
    ...               {"base": "--base", "base_node": "--base-node", "db_url": "--db"})
    '--base and --base-node need --db (one base)'
    >>> as_typed_text("requests (2) must be at least drones (3)",
    ...               {"requests": "--requests", "drones": "--drones"})
    '--requests (2) must be at least --drones (3)'
    """
    for name, option in options.items():
        alone = r"(?![\w'\"/-]|\.\w)"
        before = r"(?<![\w.'\"/-])"
        where = (before + re.escape(name) + alone if "_" in name
                 else "^" + re.escape(name) + alone + "|" + before + re.escape(name) + r"(?= \()")
        message = re.sub(where, option, message)
    return message


@contextmanager
def as_typed(*names: str, **renamed: str) -> Iterator[None]:
    """In a command: errors raised inside name these parameters as the options the user typed.

    Python code names its parameters (``budget_j must be ...``); the command that maps
    options to parameters wraps the call, so its error reads ``--budget-j must be ...``.
    ``names`` become ``--name-with-dashes``; ``renamed`` maps a parameter to its option
    where the two differ (``write_timeout_s="--write-timeout"``).
    """
    options = {name: "--" + name.replace("_", "-") for name in names} | renamed
    try:
        yield
    except DroneRangeError as exc:
        if exc.args and isinstance(exc.args[0], str):
            exc.args = (as_typed_text(exc.args[0], options), *exc.args[1:])
        raise
