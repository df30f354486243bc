"""The typer application shared by every command module, and the one place that turns errors into exit codes."""

from __future__ import annotations

import functools
import logging
import sys
from collections.abc import Callable
from typing import Any, TypeVar

import typer
from rich.console import Console
from rich.measure import Measurement
from rich.table import Table
from tqdm import tqdm

from vision_submaps.core.errors import VisionSubmapsError

app = typer.Typer(
    name="vision-submaps",
    help="Stereo region landmarks, EKF-SLAM and spectral new-area detection for hybrid metric-topological maps.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

console = Console(stderr=False)
err_console = Console(stderr=True)


def print_uncropped(table: Table) -> None:
    """Print a table whole: where the output is no terminal (a log file, a pipe) at the table's own width
    rather than at 80 columns, which would crop its right-hand columns."""
    if console.is_terminal:
        console.print(table)
        return
    width = max(console.width, Measurement.get(console, console.options.update_width(1000), table).maximum)
    Console(file=console.file, width=width).print(table)  # a console's own width caps what it prints


_state = {"debug": False, "verbose": False}
_LOG_FORMAT = "%(levelname)s %(name)s: %(message)s"


class BarSafeLogHandler(logging.Handler):
    """Log records written with ``tqdm.write``: on their own line above an active progress bar, instead of
    appended to the bar's line and then drawn over by it."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            tqdm.write(self.format(record), file=sys.stderr)
        except Exception:
            self.handleError(record)


class LazyBar:
    """A progress bar fed with ``(done, total)`` reports, shown from the first report on: work that fails
    before it starts, or has nothing to do (a cached render), prints no empty bar.

    Args:
        desc: the bar's label.
        unit: what is counted.
    """

    def __init__(self, desc: str, unit: str = "pair") -> None:
        self.desc, self.unit = desc, unit
        self.bar: tqdm | None = None

    def __call__(self, done: int, total: int) -> None:
        if self.bar is None:
            # Started at the first report, which already counts: those items are not in the rate.
            self.bar = tqdm(total=total, initial=done, desc=self.desc, unit=self.unit)
            return
        if self.bar.total != total:
            self.bar.reset(total=total)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        """Close the bar (if it was shown)."""
        if self.bar is not None:
            self.bar.close()

    def __enter__(self) -> LazyBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


F = TypeVar("F", bound=Callable[..., Any])


@app.callback()
def _root(
    debug: bool = typer.Option(False, "--debug", help="Show full tracebacks and debug logging."),
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Show info-level log messages."),
) -> None:
    """Stereo region landmarks, EKF-SLAM and spectral new-area detection for hybrid metric-topological maps."""
    _state["debug"], _state["verbose"] = debug, verbose
    level = logging.DEBUG if debug else (logging.INFO if verbose else logging.WARNING)
    handler = BarSafeLogHandler()
    handler.setFormatter(logging.Formatter(_LOG_FORMAT))
    logging.basicConfig(level=level, handlers=[handler], force=True)


def quiet_dask_logs() -> None:
    """dask.distributed's log lines (the cluster starting and stopping, workers joining) from errors on only,
    from info on with ``--verbose`` or ``--debug``: the progress bar and the table say what happens.

    Importing distributed sets its loggers' level (and, when the CLI's handler is already there, lets them
    through to it), so this is called after the engine has imported it.
    """
    verbose = _state["debug"] or _state["verbose"]
    logging.getLogger("distributed").setLevel(logging.INFO if verbose else logging.ERROR)


def handle_errors(func: F) -> F:
    """Decorate a command so that project errors become one line on stderr and exit code 1.

    Unexpected exceptions also give one line (with the exception type) unless ``--debug`` was given, in which
    case the traceback is shown.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except typer.Exit:
            raise
        except VisionSubmapsError as exc:
            if _state["debug"]:
                raise
            err_console.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
            sys.exit(1)
        except KeyboardInterrupt:
            err_console.print("[bold red]interrupted[/]")
            sys.exit(130)
        except Exception as exc:  # noqa: BLE001 - the CLI boundary is where unknown errors are reported
            if _state["debug"]:
                raise
            err_console.print(
                f"[bold red]error:[/] {type(exc).__name__}: {exc} (run with --debug for the traceback)",
                highlight=False,
                soft_wrap=True,
            )
            sys.exit(1)

    return wrapper  # type: ignore[return-value]
