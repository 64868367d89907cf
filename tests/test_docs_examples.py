"""Every shell block the docs mark as an example runs, and prints what the page shows.

A block is a ```` ```sh ```` fence right after a line ``<!-- example -->`` (invisible on the
rendered page).  Each ``$ `` line is one command, run with bash with the venv's ``bin`` first
on PATH; the commands of one block run in order in one fresh directory (a later one may read
what an earlier one wrote), so each block is one test and the tests run in any order.  The
lines below a command, up to the next ``$`` line, are its expected output (stdout and stderr
together).  ``...`` alone on a line
stands for any number of lines, inside a line for any text.  A command exits 0 unless its line
ends with ``# exits N``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
FENCE = re.compile(r"^<!-- example -->\n```sh\n(.*?)^```$", re.MULTILINE | re.DOTALL)
EXIT = re.compile(r"#\s*exits\s+(\d+)\s*$")
TIMEOUT_S = 300


@dataclass(frozen=True)
class Example:
    """One ``$`` command of a marked block and the output the page shows for it."""

    where: str
    command: str
    exit_code: int
    expected: tuple[str, ...]


def examples(docs: Path = DOCS) -> list[Example]:
    """Every command of every marked block under ``docs``, in page order."""
    found: list[tuple[str, str, list[str]]] = []
    for page in sorted(docs.rglob("*.md")):
        text = page.read_text()
        for block in FENCE.finditer(text):
            where = f"{page.relative_to(docs)}:{text.count(chr(10), 0, block.start()) + 1}"
            for row in block.group(1).splitlines():
                if row.startswith("$ "):
                    found.append((where, row[2:], []))
                elif not found or found[-1][0] != where:
                    raise ValueError(f"{where}: an example block must start with a '$ ' line")
                else:
                    found[-1][2].append(row)
    return [Example(where, command, int(m.group(1)) if (m := EXIT.search(command)) else 0,
                    tuple(expected)) for where, command, expected in found]


def output_pattern(expected: tuple[str, ...]) -> re.Pattern:
    """The expected lines as a regular expression over the whole (normalized) output."""
    parts = []
    for line in expected:
        if line.strip() == "...":
            parts.append(r"(?:[^\n]*\n)*?")
        else:
            parts.append(".*".join(map(re.escape, line.rstrip().split("..."))) + r"\n")
    return re.compile("".join(parts))


def normalized(output: str) -> str:
    """Output with trailing blanks and carriage-return progress lines removed."""
    lines = [line.rsplit("\r", 1)[-1].rstrip() for line in output.splitlines()]
    return "".join(line + "\n" for line in lines)


EXAMPLES = examples()
BLOCKS = {where: tuple(e for e in EXAMPLES if e.where == where)
          for where in dict.fromkeys(e.where for e in EXAMPLES)}
"""The examples by block (page and line of the fence), in page order."""


def test_the_docs_mark_examples():
    """The collector finds the marked blocks (a renamed marker would silently test nothing)."""
    assert len(EXAMPLES) >= 10
    assert {e.where.split("/")[0] for e in EXAMPLES} >= {"guide", "reference"}


def test_output_pattern_matches_and_refuses():
    pattern = output_pattern(("a ... c", "...", "end"))
    assert pattern.fullmatch("a b c\nx\ny\nend\n")
    assert pattern.fullmatch("a  c\nend\n")
    assert not pattern.fullmatch("a b c\nx\n")
    assert not output_pattern(("exact",)).fullmatch("exact but more\n")


def run_example(example: Example, directory: Path) -> None:
    """Run one command in ``directory``; its exit code and output must be the page's."""
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
           "COLUMNS": "100"}
    done = subprocess.run(["bash", "-c", example.command], cwd=directory, env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=TIMEOUT_S, stdin=subprocess.DEVNULL)
    output = normalized(done.stdout)
    assert done.returncode == example.exit_code, (example.where, example.command, output)
    if example.expected:
        assert output_pattern(example.expected).fullmatch(output), (
            f"{example.where}: `{example.command}` printed\n{output}\nexpected\n"
            + "\n".join(example.expected))


@pytest.mark.parametrize("where", BLOCKS, ids=[f"{w} {BLOCKS[w][0].command}" for w in BLOCKS])
def test_example_runs_and_prints_what_the_page_shows(where: str, tmp_path):
    for example in BLOCKS[where]:
        run_example(example, tmp_path)
