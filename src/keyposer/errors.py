"""The exception types keyposer raises for bad input: a motion file, or a request."""

from __future__ import annotations


def one_line(text: str) -> str:
    """``text`` with line breaks and other control characters shown as escapes (file names and
    marker labels come from the file, and an error must stay one line)."""
    return "".join(c if c.isprintable() or c == " " else repr(c)[1:-1] for c in text)


class MotionFileError(ValueError):
    """A motion file (or an option about one) is not what keyposer can use.

    The message names the file, where in it (line or frame) and what is wrong,
    so the CLI prints it as one line and exits with status 2.
    """

    def __init__(self, path: object, what: str, *, line: int | None = None, frame: int | None = None):
        self.path = str(path) if path is not None else None
        self.line = line
        self.frame = frame
        self.what = one_line(what)
        where = ""
        if line is not None:
            where = f", line {line}"
        elif frame is not None:
            where = f", frame {frame}"
        self.where = where.lstrip(", ")
        prefix = f"{one_line(self.path)}{where}: " if self.path else ""
        super().__init__(f"{prefix}{self.what}")

    def without_path(self) -> str:
        """The message without the file name (for a table whose row already names the file)."""
        return f"{self.where}: {self.what}" if self.where else self.what


class RequestError(ValueError):
    """A request that cannot be run: the message names the setting and what it allows."""
