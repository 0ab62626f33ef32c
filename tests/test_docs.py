"""The documents tell the truth: README's test count, its exit codes, every documented command line.

A ``logtool ...`` command line of the documents (a line of a fenced block, or an
inline code span, in README.md, DEVELOPERS.md, sample_logs/README.md and
docs/*.md) must name commands that exist and only options those commands have,
as their ``--help`` shows them (the CLI's own text, whatever builds it).  Words
that are not options (arguments, placeholders such as ``LOG...``, choice values)
are not checked; a placeholder for a command is written in capitals too
(``logtool NAME ...``), since a lower-case word there is read as a command.
"""

from __future__ import annotations

import functools
import re
import shlex
import subprocess
import sys
from pathlib import Path

from typer.testing import CliRunner

from conftest import WHOLE_SUITE_COUNT
from logtool.cli import app

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCUMENTS = [README, ROOT / "DEVELOPERS.md", ROOT / "sample_logs" / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
# README's "about N tests" may be this far off the count pytest collects (README says so): ordinary
# additions do not break it, a figure from another era of the suite does
COUNT_TOLERANCE = 0.15

FENCE = re.compile(r"^```[^\n]*\n(.*?)^```", re.S | re.M)
SPAN = re.compile(r"`([^`\n]+(?:\n[^`\n]+)*)`")
# a command line: `logtool` (as typed, from .venv/bin/, or timed), then an option or a word (a command,
# not the `logtool simulation: ...` of a message)
COMMAND = re.compile(r"^(?:\$ |time |\.venv/bin/)*logtool (?=-|[a-z][\w-]*(?:\s|$))")
OPTION = re.compile(r"--?[A-Za-z][\w-]*")
# an option line of click's help ("  -o, --out PATH  ...") or of rich's boxed help ("│ --out -o PATH ...")
HELP_OPTION_LINE = re.compile(r"^(?:  |│ +)(-\S.*?)(?:\s{2,}|$)", re.M)
runner = CliRunner()


def documented_command_lines() -> list[tuple[str, str]]:
    """(document, command line) for every ``logtool ...`` command line of the documents."""
    out = []
    for doc in DOCUMENTS:
        text = doc.read_text()
        name = str(doc.relative_to(ROOT))
        for block in FENCE.findall(text):
            for line in block.replace("\\\n", " ").splitlines():
                if COMMAND.match(line.strip()):
                    out.append((name, line.strip()))
        for span in SPAN.findall(FENCE.sub("", text)):
            line = " ".join(span.split())
            if COMMAND.match(line):
                out.append((name, line))
    return out


@functools.lru_cache(maxsize=None)
def _help(path: tuple[str, ...]) -> tuple[int, str]:
    """Exit code and text of ``logtool PATH... --help``."""
    r = runner.invoke(app, [*path, "--help"])
    return r.exit_code, r.stdout


def _is_group(help_text: str) -> bool:
    usage = next((line for line in help_text.splitlines() if "Usage:" in line), "")
    return "COMMAND" in usage


def _options(help_text: str) -> set[str]:
    return {opt for head in HELP_OPTION_LINE.findall(help_text) for opt in OPTION.findall(head)}


def command_line_problems(line: str) -> list[str]:
    """What is out of date in a documented ``logtool ...`` line: an unknown command, options it lacks."""
    words = [w.strip("[]") for w in shlex.split(COMMAND.sub("", line, count=1), comments=True)]
    words = [w for w in words if w]
    path: tuple[str, ...] = ()
    code, text = _help(path)
    while _is_group(text) and words and not words[0].startswith("-"):
        path = (*path, words.pop(0))
        code, text = _help(path)
        if code != 0:
            return [f"no command `{' '.join(('logtool', *path))}` (a placeholder is written in capitals)"]
    known = _options(text)
    return [f"`{' '.join(('logtool', *path))}` has no option {w.split('=')[0]}"
            for w in words if OPTION.fullmatch(w.split("=")[0]) and w.split("=")[0] not in known]


def test_the_checker_finds_the_command_lines_and_refuses_what_does_not_exist():
    lines = [line for _, line in documented_command_lines()]
    assert "logtool identify flight.bin --out flight.model.json      # ARX221 + FOPTD + RLS, validated" in lines
    assert "logtool inspect --help" in lines and len(lines) > 30, lines
    assert not any(line.startswith("logtool simulation:") for line in lines)  # a message, not a command
    assert command_line_problems("logtool fleet query DATASET \"SQL\" [--format table|csv|json]") == []
    assert command_line_problems("logtool identify a.bin -o m.json --json --out=m.json") == []
    assert command_line_problems("logtool nope --out x") == [
        "no command `logtool nope` (a placeholder is written in capitals)"]
    assert command_line_problems("logtool fleet nope") == [
        "no command `logtool fleet nope` (a placeholder is written in capitals)"]
    assert not COMMAND.match("logtool NAME ...")  # a placeholder, not a command
    assert command_line_problems("logtool identify a.bin --nope 3 -q") == [
        "`logtool identify` has no option --nope", "`logtool identify` has no option -q"]
    assert command_line_problems("logtool --nope") == ["`logtool` has no option --nope"]


def test_every_documented_command_line_names_commands_and_options_that_exist():
    problems = [f"{doc}: {line!r}: {p}" for doc, line in documented_command_lines()
                for p in command_line_problems(line)]
    assert not problems, "\n".join(problems)


def _collected_test_count(config) -> int:
    """The number of tests of the suite: this session's, when it collected the whole suite, else a subprocess's."""
    count = config.stash.get(WHOLE_SUITE_COUNT, None)
    if count is not None:
        return count
    r = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider",
                        str(ROOT / "tests")], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return int(re.search(r"^(\d+) tests? collected", r.stdout, re.M).group(1))


def test_readme_quotes_the_number_of_tests_pytest_collects(request):
    quoted = re.findall(r"about ([\d,]+) tests", README.read_text())
    assert len(quoted) == 1, f"README.md should say 'about N tests' once, found {quoted}"
    documented = int(quoted[0].replace(",", ""))
    collected = _collected_test_count(request.config)
    assert abs(documented - collected) <= COUNT_TOLERANCE * collected, (
        f"README.md says about {documented} tests, pytest collects {collected}: update the figure")


def test_readme_states_the_exit_codes_the_cli_gives(tmp_path):
    usage = runner.invoke(app, ["inspect", "--no-such-option"]).exit_code
    user = runner.invoke(app, ["inspect", str(tmp_path / "missing.bin")]).exit_code
    assert (user, usage) == (1, 2)
    text = " ".join(README.read_text().split())
    assert f"exit code {user} ({usage} for a usage error" in text, "README.md: the exit codes are out of date"
