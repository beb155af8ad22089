"""Regenerate the field table of ``docs/config.md`` from the config models:
``python -m turbagg.config_docs docs/config.md``."""
import sys
from pathlib import Path

from turbagg.config import config_reference_markdown

BEGIN, END = "<!-- fields:begin -->", "<!-- fields:end -->"


def main(path: str) -> None:
    p = Path(path)
    text = p.read_text()
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    p.write_text(head + BEGIN + "\n" + config_reference_markdown() + "\n" + END + tail)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "docs/config.md")
