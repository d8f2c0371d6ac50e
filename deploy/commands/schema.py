"""`pursuit schema`: the wire written out from messages/ for clients in other languages, as a
document for humans (WIRE.md) and as JSON Schema (wire.schema.json).

    pursuit schema                          # WIRE.md's text on standard output
    pursuit schema --format json            # wire.schema.json's text on standard output
    pursuit schema --out DIR                # both files into DIR
    ./deploy/pursuit schema --out messages  # regenerate the committed copies

Imports messages/ alone (numpy and msgpack): it runs where MuJoCo, Zenoh or Rerun are not
installed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from deploy.errors import UsageError

FORMATS = ("markdown", "json", "both")
REGENERATE = "./deploy/pursuit schema --out messages"


def documents(form: str = "both") -> dict[str, str]:
    """File name → text of the documents of ``form`` (markdown, json or both)."""
    from messages.describe import MARKDOWN_FILE, SCHEMA_FILE, schema_text
    from messages.describe_markdown import markdown

    made = {}
    if form in ("markdown", "both"):
        made[MARKDOWN_FILE] = markdown()
    if form in ("json", "both"):
        made[SCHEMA_FILE] = schema_text()
    return made


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = ("Write the wire (envelope, encoding, every message's fields, the key layout) as "
                          "Markdown and as JSON Schema, generated from the declarations in messages/.")
    parser.add_argument("--out", type=Path, metavar="DIR",
                        help="write the files into DIR (created if missing); without it, print one format")
    parser.add_argument("--format", choices=FORMATS, default=None,
                        help="which document(s); default: both with --out, markdown without")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    form = args.format or ("both" if args.out is not None else "markdown")
    if args.out is None:
        if form == "both":
            raise UsageError("--format both writes two files: give --out DIR")
        (text,) = documents(form).values()
        sys.stdout.buffer.write(text.encode("utf-8"))
        sys.stdout.flush()
        return 0
    if args.out.exists() and not args.out.is_dir():
        raise UsageError(f"--out {args.out} is not a directory")
    args.out.mkdir(parents=True, exist_ok=True)
    for name, text in documents(form).items():
        path = args.out / name
        path.write_text(text, encoding="utf-8")
        print(path)
    return 0
