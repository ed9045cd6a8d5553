"""The command line of the docs' regeneration scripts: ``-h``/``--help`` prints the script's
docstring (its usage lines first) and exits without regenerating anything; an option the script
does not know is refused (exit 2), so that a typo does not start minutes of fits that write the
shipped files."""

from __future__ import annotations

import os
import sys


def check_args(doc: str, known: tuple[str, ...] = (), argv: list[str] | None = None) -> list[str]:
    """The script's arguments (``sys.argv[1:]`` unless ``argv``) after the checks above;
    ``known``: the options it takes (their values are not checked here)."""
    args = list(sys.argv[1:] if argv is None else argv)
    prog = os.path.basename(sys.argv[0]) or "script"
    if any(a in ("-h", "--help") for a in args):
        print(doc.strip())
        print("\noptions: " + (", ".join(known) if known else "none") + "; -h, --help: this text")
        raise SystemExit(0)
    unknown = [a for a in args if a.startswith("-") and a not in known]
    if unknown:
        print(f"{prog}: error: unknown option {unknown[0]!r} (options: "
              f"{', '.join(known) if known else 'none'}; -h for help)", file=sys.stderr)
        raise SystemExit(2)
    return args
