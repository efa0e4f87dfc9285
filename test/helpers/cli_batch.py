"""Run several `ladle-twin` commands in one Python process (the fuzz set's start-up cost is
mostly imports): argv is a JSON list of argument lists; prints a JSON list of {returncode,
stdout, stderr}, each command's streams its own. An exception main() lets through is printed
as Python would (a traceback, exit 1)."""

from __future__ import annotations

import contextlib
import io
import json
import sys
import traceback

from ladle_twin_ros.cli import main


def run(args: list[str]) -> dict[str, object]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(args)
        except SystemExit as exc:  # argparse refusing the arguments
            code = exc.code if isinstance(exc.code, int) else 1
        except Exception:
            traceback.print_exc()
            code = 1
    return {"returncode": code, "stdout": out.getvalue(), "stderr": err.getvalue()}


if __name__ == "__main__":
    print(json.dumps([run(args) for args in json.loads(sys.argv[1])]))
