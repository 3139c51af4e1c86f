"""The docs' code runs as written: every ``.. code-block:: python`` of a page is executed in order in one
namespace (as a reader pastes them into one session), and every ``kornia-selc`` command line of a bash block
parses and names a shipped recipe."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from kornia_selc.cli import build_parser
from kornia_selc.train.config import load_config

DOCS = Path(__file__).resolve().parent.parent / "docs"
PYTHON_PAGES = ["getting_started", "tutorial_opencv", "tutorial_kornia", "evaluation", "tracking", "architecture"]
COMMAND_PAGES = ["getting_started", "training", "evaluation", "tutorial_opencv", "conventions"]


def code_blocks(page: str, language: str) -> list[tuple[int, str]]:
    """``(line number, code)`` of each ``.. code-block:: <language>`` of ``docs/<page>.rst``."""
    lines = (DOCS / f"{page}.rst").read_text().splitlines()
    blocks = []
    k = 0
    while k < len(lines):
        if re.match(rf"\s*\.\. code-block:: {language}\s*$", lines[k]):
            start = k + 1
            k += 1
            while k < len(lines) and (lines[k].strip().startswith(":") or not lines[k].strip()):
                k += 1  # options and the blank line
            body = []
            while k < len(lines) and (not lines[k].strip() or lines[k].startswith("    ")):
                body.append(lines[k])
                k += 1
            indent = min(len(b) - len(b.lstrip()) for b in body if b.strip())
            blocks.append((start, "\n".join(b[indent:] for b in body).strip() + "\n"))
        else:
            k += 1
    return blocks


def test_no_untested_python_in_literal_blocks() -> None:
    """Python in a page must sit in a ``code-block:: python`` (tested here), not in a bare ``::`` block."""
    for page in sorted({*PYTHON_PAGES, *COMMAND_PAGES, "training"}):
        text = (DOCS / f"{page}.rst").read_text()
        for match in re.finditer(r"::\n\n((?:    .*\n|\n)+)", text):
            if not text[: match.start()].rstrip().endswith(("code-block:: python", "code-block:: bash")):
                block = match.group(1)
                assert "import " not in block and "(" not in block, f"{page}.rst: untested code:\n{block}"


@pytest.mark.parametrize("page", PYTHON_PAGES)
def test_python_blocks_run(page: str, tmp_path: Path, monkeypatch) -> None:
    blocks = code_blocks(page, "python")
    assert blocks, f"{page}.rst has no python block"
    monkeypatch.chdir(tmp_path)  # blocks that write files write here
    namespace: dict = {"__name__": f"docs_{page}"}
    for line, code in blocks:
        try:
            exec(compile(code, f"docs/{page}.rst:{line}", "exec"), namespace)
        except Exception as exc:  # report which block broke, with its line in the page
            raise AssertionError(f"docs/{page}.rst, code block at line {line} fails: {exc!r}\n{code}") from exc
    if page == "tutorial_opencv":
        _check_opencv_tutorial_claims(namespace["results"])


def _check_opencv_tutorial_claims(results: dict) -> None:
    """What the text under the tutorial's comparison says about the numbers the snippet prints."""
    lk, selc = results["same exposure", "LK"], results["same exposure", "SELC"]
    assert lk["median_px"] < selc["median_px"], "text: with the same exposure LK is the more precise"
    assert lk["within_1px"] > selc["within_1px"], "text: with the same exposure LK has more points within 1 px"
    lk, selc = results["exposure halved", "LK"], results["exposure halved", "SELC"]
    n = lk["points"]
    assert lk["within_1px"] < 0.2 * n < 0.5 * n < selc["within_1px"], "text: LK keeps almost none, SELC most"


def command_lines(page: str) -> list[list[str]]:
    """The ``kornia-selc ...`` (or ``... -m kornia_selc ...``) commands of the bash blocks of a page."""
    commands = []
    for _, code in code_blocks(page, "bash"):
        for line in code.replace("\\\n", " ").splitlines():
            for part in line.split("#")[0].split("&&"):
                words = shlex.split(part)
                if words[:1] == ["kornia-selc"]:
                    commands.append(words[1:])
                elif "kornia_selc" in words and words[words.index("kornia_selc") - 1] == "-m":
                    commands.append(words[words.index("kornia_selc") + 1 :])
    return commands


def test_command_lines_parse_and_recipes_exist() -> None:
    parser = build_parser()
    seen = 0
    for page in COMMAND_PAGES:
        for argv in command_lines(page):
            args = parser.parse_args(argv)
            if getattr(args, "config", None):
                load_config(args.config)  # a shipped recipe or a file: must load
            seen += 1
    assert seen >= 10
