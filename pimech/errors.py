"""The one exception family pimech raises for bad input.

Every message has one phrasing: ``"<where>: <what is wrong>"``, where *where*
names the file (or ``poses[17]``, ``<array>``) so a batch job's log line is
enough to find the culprit. Errors pickle (they cross process pools) and can
be *relocated*: a caller that knows more context prefixes ``where``
(``poses[2]`` becomes ``scene_gt.json: poses[2]``) without losing the class or
the failing index.
"""

from __future__ import annotations

from typing import Any


class PimechError(ValueError):
    """Bad input: a model, an option or a pose that pimech cannot use.

    Parameters
    ----------
    where : str
        The file name, ``<bytes>``, ``<array>`` or ``poses[i]``.
    what : str
        What is wrong, lower case, no trailing period.
    """

    def __init__(self, where: str, what: str) -> None:
        self.where = where
        self.what = what
        super().__init__(f"{where}: {what}")

    def _extra(self) -> tuple[Any, ...]:
        return ()

    def __reduce__(self) -> tuple[Any, ...]:
        # ``Exception.__reduce__`` would call ``cls(message)``, which lacks ``what``.
        return (type(self), (self.where, self.what, *self._extra()))

    def relocated(self, prefix: str) -> PimechError:
        """The same error with ``where`` prefixed by ``prefix`` (``"prefix: where"``)."""
        where = f"{prefix}: {self.where}" if self.where else prefix
        return type(self)(where, self.what, *self._extra())


class GeometryError(PimechError):
    """A model that cannot be loaded or analysed (HTTP 422, CLI exit 2)."""


class FormatError(GeometryError):
    """A model in a format pimech does not read (HTTP 415)."""


class PoseError(PimechError):
    """A pose label that is not a proper rigid motion, or a malformed pose file.

    ``index`` is the position of the first bad pose in the batch (flattened,
    row-major over the leading dimensions), or ``None`` when the whole batch is
    malformed.
    """

    def __init__(self, where: str, what: str, index: int | None = None) -> None:
        self.index = index
        super().__init__(where, what)

    def _extra(self) -> tuple[Any, ...]:
        return (self.index,)


class MalformedPoses(PoseError):
    """Pose bytes that are not the format they claim: unparseable JSON, NPY or Arrow
    (HTTP 400, CLI exit 2)."""


class OptionError(PimechError):
    """An analysis option outside its domain."""


class BudgetError(PimechError):
    """An analysis that would exceed its work budget (HTTP 422, CLI exit 2)."""


class OutputError(PimechError):
    """An output a batch job must not write: inside one of its inputs, or over
    a file it did not write (CLI exit 2, or a listed failure)."""


class TooLarge(PimechError):
    """Input over a size limit, found before it is materialised (HTTP 413, CLI exit 2)."""

    def __init__(self, where: str, what: str, limit: int = 0) -> None:
        self.limit = limit
        super().__init__(where, what)

    def _extra(self) -> tuple[Any, ...]:
        return (self.limit,)


class PimechWarning(UserWarning):
    """Input pimech can use but a person should hear about (the CLI prints it as one
    ``pimech: warning:`` line): a key another tool wrote that pimech does not read."""


def internal_error(exc: BaseException) -> str:
    """How a failure that is not bad input is reported on one line (a bug: the message says so)."""
    return f"internal error ({type(exc).__name__}: {str(exc)[:200]})"
