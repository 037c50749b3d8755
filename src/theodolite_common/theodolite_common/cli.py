"""What every command-line tool of the workspace does the same way: its help from its
module docstring, and a failure as one line naming the problem, never a traceback."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable


def doc_parser(prog: str, doc: str, epilog: bool = True) -> argparse.ArgumentParser:
    """A parser whose description is the first paragraph of ``doc`` and whose epilog
    (kept as written) is the rest."""
    head, _, rest = doc.strip().partition("\n\n")
    return argparse.ArgumentParser(
        prog=prog,
        description=head.replace("``", ""),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=rest if epilog and rest else None,
    )


def one_line(prog: str, func: Callable[[], int | None], errors: tuple = (ValueError,)) -> int:
    """Run ``func``; an error of ``errors`` (a user's mistake or a bad input file) or an
    OSError becomes ``prog: message`` on stderr and exit status 1. A closed pipe
    (``prog ... | head``) is not an error: exit 0 with stdout silenced."""
    try:
        rc = func()
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except errors as err:
        print(f"{prog}: {err}", file=sys.stderr)
        return 1
    except OSError as err:
        where = f"{err.filename}: " if err.filename else ""
        print(f"{prog}: {where}{err.strerror or err}", file=sys.stderr)
        return 1
    return rc if isinstance(rc, int) else 0
