"""The docs' code runs as written: every ``.. code-block:: python`` of a page is executed in order in one
namespace (as a reader pastes them into one session), and every ``kornia-selc`` command line of a bash block
parses and names a shipped recipe. The built HTML (``tools/test.sh`` builds it before the tests) has no
link to a missing page or anchor, and no text turned into a mail link."""

from __future__ import annotations

import importlib.util
import re
import shlex
from html.parser import HTMLParser
from pathlib import Path

import pytest

from kornia_selc.cli import build_parser
from kornia_selc.train.config import load_config

DOCS = Path(__file__).resolve().parent.parent / "docs"
BUILT = DOCS / "_build" / "html"
#: Every page with a python block.
PYTHON_PAGES = sorted(p.stem for p in DOCS.glob("*.rst") if ".. code-block:: python" in p.read_text())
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


class _Links(HTMLParser):
    """The ``id`` attributes and the link targets of one HTML page."""

    def __init__(self) -> None:
        super().__init__()
        self.ids: set[str] = set()
        self.hrefs: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        values = dict(attrs)
        if values.get("id"):
            self.ids.add(str(values["id"]))
        if tag == "a" and values.get("href"):
            self.hrefs.append(str(values["href"]))


def broken_links(root: Path) -> list[str]:
    """``page -> link`` for every relative link of the HTML pages under ``root`` to a missing file or anchor,
    and every ``mailto:`` link (the docs have no e-mail address: such a link is text docutils took for one)."""
    pages = {}
    for path in root.rglob("*.html"):
        parser = _Links()
        parser.feed(path.read_text(errors="replace"))
        pages[path.resolve()] = parser
    broken = []
    for path, parser in pages.items():
        for href in parser.hrefs:
            if href.startswith("mailto:"):
                broken.append(f"{path.relative_to(root.resolve())} -> {href}")
            if re.match(r"^[a-z][a-z0-9+.-]*:", href):
                continue
            file, _, anchor = href.partition("#")
            target = (path.parent / file).resolve() if file else path
            if target.suffix == ".html":
                ok = target in pages and (not anchor or anchor in pages[target].ids)
            else:
                ok = target.exists()
            if not ok:
                broken.append(f"{path.relative_to(root.resolve())} -> {href}")
    return broken


@pytest.mark.skipif(not (BUILT / "index.html").is_file(), reason="docs not built (tools/test.sh builds them first)")
def test_built_docs_have_no_broken_links() -> None:
    assert broken_links(BUILT) == []


def test_only_real_addresses_become_mail_links() -> None:
    spec = importlib.util.spec_from_file_location("docs_conf", DOCS / "conf.py")
    conf = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(conf)
    for text in ("MMA@3", "err@10", "prec@0.5", "rec@0.5"):
        assert conf._NOT_A_DOMAIN.match(f"mailto:{text}"), text
    for address in ("someone@example.org", "a.b@kornia.github.io"):
        assert not conf._NOT_A_DOMAIN.match(f"mailto:{address}"), address


def test_numbers_in_the_text_are_those_of_the_code() -> None:
    from kornia_selc import MatchConfig, SELCDescriptor
    from kornia_selc.optical_flow import lk_search_pyramid

    params = sum(p.numel() for p in SELCDescriptor.from_pretrained().parameters())
    for path in (DOCS / "index.rst", DOCS.parent / "README.md"):
        assert f"{params:,}-parameter" in " ".join(path.read_text().split()), path
    tutorial = " ".join((DOCS / "tutorial_opencv.rst").read_text().split())
    config = MatchConfig()
    assert f"``mutual_threshold`` pixels ({config.mutual_threshold:g} px by default)" in tutorial
    assert f"``min_confidence`` ({config.min_confidence:g})" in tutorial
    reach = [lk_search_pyramid((480, 640), config, w, 3).reach for w in (5, 21, 41)]
    assert f"``maxLevel=3``, {' / '.join(f'{r:g}' for r in reach)} px for a 5x5 / 21x21 / 41x41" in tutorial
