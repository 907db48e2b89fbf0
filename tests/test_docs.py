"""docs/model.md is the document the repository cites for its model, so the citations must hold.

* every citation of one of its sections, anywhere in the repository, names a section it has, and
  its own cross-references (a bare section sign) do too;
* its sections are numbered 1 to 9, with 2.1 and 2.2, as the citations assume;
* its parameter tables, polynomial coefficients and the paper's Table I agree with the code;
* no file cites the project's former brief by name (that document is not in the repository);
* every relative link of README.md and docs/*.md reaches a file and, with an anchor, a heading of
  it; every ``cosim COMMAND --option`` they show is one the command line has;
* they give no commit hash, load figure, time of day or date as where a figure came from.
"""

from __future__ import annotations

import argparse
import math
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from cosim.reports.table import PAPER_TABLE
from fmu_plant import bench_model, physics, pid_model

ROOT = Path(__file__).resolve().parent.parent
MODEL = ROOT / "docs" / "model.md"

#: Folders of generated or installed files, never part of a checkout's text.
SKIP_DIRS = {".git", "build", "results", "__pycache__", ".pytest_cache", ".ruff_cache", "node_modules"}

SECTION = "\u00a7"  # the section sign, written as an escape so this file cites nothing itself
NUMBER = r"\d+(?:\.\d+)?"
#: A citation: the file name, the section sign and a number, and the numbers of a list that follows
#: (", 7", " and §7", " or §2.1"; a word after the comma ends it).
CITATION = re.compile(
    rf"model\.md\s?{SECTION}\s?({NUMBER})((?:\s?(?:,|and|or)\s?{SECTION}?\s?{NUMBER}(?![\w.]*\w))*)"
)
BARE = re.compile(rf"{SECTION}\s?({NUMBER})")


def _sections() -> list[str]:
    """The numbers of docs/model.md's numbered headings, in order (``## 2. ...`` and ``### 2.1 ...``)."""
    numbers = []
    for line in MODEL.read_text(encoding="utf-8").splitlines():
        m = re.match(r"^(##|###) (\d+(?:\.\d+)?)\.?\s", line)
        if m:
            numbers.append(m.group(2))
    return numbers


def _repository_files() -> list[Path]:
    """The repository's files: git's list where this is a checkout, else every file under ROOT."""
    if shutil.which("git") and (ROOT / ".git").exists():
        listing = ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"]
        proc = subprocess.run(listing, cwd=ROOT, capture_output=True, check=True)
        return [ROOT / name for name in proc.stdout.decode().split("\0") if name]
    return [p for p in ROOT.rglob("*") if p.is_file() and not SKIP_DIRS & set(p.relative_to(ROOT).parts)]


def _texts() -> dict[Path, str]:
    out = {}
    for path in _repository_files():
        if path == Path(__file__).resolve() or not path.is_file():
            continue
        try:
            out[path] = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:  # a binary file (a figure): it cites nothing
            continue
    return out


def _cited(text: str) -> list[tuple[int, str]]:
    """``(line, section)`` for every section cited in ``text``."""
    found = []
    for m in CITATION.finditer(text):
        line = text.count("\n", 0, m.start()) + 1
        found.append((line, m.group(1)))
        found += [(line, n) for n in re.findall(NUMBER, m.group(2))]
    return found


def test_sections_are_numbered_as_cited():
    assert _sections() == ["1", "2", "2.1", "2.2", "3", "4", "5", "5.1", "5.2", "5.3", "6", "7", "8", "9"]


def test_citation_pattern_reads_lists_and_stops_at_words():
    text = (f"model.md {SECTION}4, 7 and model.md {SECTION}5 and {SECTION}7; model.md {SECTION}2.2, last one; "
            f"{SECTION}2.1.")
    assert [n for _, n in _cited(text)] == ["4", "7", "5", "7", "2.2"]


def test_every_citation_names_a_section_of_model_md():
    sections = set(_sections())
    texts = _texts()
    assert MODEL in texts, "docs/model.md is missing"
    cited = [(path, line, n) for path, text in texts.items() for line, n in _cited(text)]
    assert len(cited) > 50, "the search for citations found almost none: is the pattern broken?"
    bad = [f"{path.relative_to(ROOT)}:{line}: {SECTION}{n}" for path, line, n in cited if n not in sections]
    assert not bad, "citations of sections docs/model.md does not have:\n" + "\n".join(bad)


def test_cross_references_inside_model_md_exist():
    sections = set(_sections())
    text = MODEL.read_text(encoding="utf-8")
    bad = [m.group(0) for m in BARE.finditer(text) if m.group(1) not in sections]
    assert not bad, f"docs/model.md refers to sections it does not have: {bad}"


@pytest.mark.skipif(shutil.which("git") is None or not (ROOT / ".git").exists(), reason="needs a git checkout")
def test_no_file_names_the_former_brief():
    word = "SP" + "EC"  # assembled, so that this file does not match itself
    proc = subprocess.run(
        ["git", "grep", "--untracked", "-n", "-w", "-I", word, "--", ".", ":(exclude)tests/golden"],
        cwd=ROOT, capture_output=True, text=True,
    )
    assert proc.returncode in (0, 1), proc.stderr
    assert proc.returncode == 1, f"files cite a document the repository does not have:\n{proc.stdout}"


# ----------------------------------------------------------------------------------------------
# The tables of docs/model.md against the code
# ----------------------------------------------------------------------------------------------


def _section_text(number: str) -> str:
    """The text of one numbered section, up to the next numbered heading."""
    text = MODEL.read_text(encoding="utf-8")
    heading = re.compile(r"^(?:##|###) (\d+(?:\.\d+)?)\.?\s", re.M)
    starts = [(m.group(1), m.start()) for m in heading.finditer(text)]
    for i, (n, start) in enumerate(starts):
        if n == number:
            return text[start : starts[i + 1][1] if i + 1 < len(starts) else len(text)]
    raise AssertionError(f"docs/model.md has no section {number}")


def _rows(text: str) -> list[list[str]]:
    """Cells of the Markdown table rows whose first cell names variables in backquotes."""
    rows = []
    for line in text.splitlines():
        if line.startswith("| `"):
            rows.append([c.strip() for c in re.split(r"(?<!\\)\|", line.strip().strip("|"))])  # "\|" is a pipe
    return rows


def _number(cell: str) -> float:
    m = re.match(r"[-+]?\d[\d.]*(?:e[-+]?\d+)?", cell)
    assert m, f"no number at the start of the cell {cell!r}"
    return float(m.group(0))


def _unit(unit: str) -> str:
    """A unit written either way (``N.s/m2`` in the FMU, ``N s/m^2`` in the document), compared."""
    return "" if unit in ("-", "1", "") else re.sub(r"[\s.^]", "", unit)


def test_parameter_table_matches_the_bench_fmu():
    variables = {
        v.name: v for v in bench_model.variables() if v.causality == "parameter" or v.variability == "constant"
    }
    seen = set()
    for cells in _rows(_section_text("2.2")):
        names = [n for n in re.findall(r"`([^`]+)`", cells[0]) if n in variables]
        for name in names:
            v = variables[name]
            assert math.isclose(_number(cells[2]), float(v.start), rel_tol=1e-12), (name, cells[2], v.start)
            assert _unit(cells[1]) == _unit(v.unit), (name, cells[1], v.unit)
            seen.add(name)
    assert seen == set(variables), f"docs/model.md §2.2 lacks {sorted(set(variables) - seen)}"


def test_calibration_ranges_match_the_code():
    """The *calibration* column of §2.2 is what ``cosim calibrate`` enforces on the bounds."""
    ranges = {}
    for cells in _rows(_section_text("2.2")):
        if len(cells) != 6:  # the bench's table: name, unit, default, accepted, calibration, why
            continue
        name = re.findall(r"`([^`]+)`", cells[0])[0]
        found = re.findall(r"([-+\d.e]+)\.\.([-+\d.e]+)", cells[4])
        if found:
            ranges[name] = tuple(float(x) for x in found[-1])
    assert ranges == physics.PLAUSIBLE_RANGES


def test_pid_table_matches_the_pid_fmu():
    parameters = {v.name: v for v in pid_model.PID_PARAMETERS}
    seen = set()
    for cells in _rows(_section_text("3")):
        name = cells[0].strip("`")
        if name in parameters and cells[1] == "parameter":
            assert math.isclose(_number(cells[3]), float(parameters[name].start), rel_tol=1e-12), name
            assert _unit(cells[2]) == _unit(parameters[name].unit), (name, cells[2])
            seen.add(name)
    assert seen == set(parameters)


def test_polynomial_fit_and_limits_match_the_code():
    text = _section_text("2.1")
    fit = physics.polynomial_fit()
    for label, coefficients in (("Qin5", fit.q_in), ("Qout5", fit.q_out)):
        m = re.search(rf"^{label}\s*:(.*)$", text, re.M)
        assert m, f"no coefficient line {label} in docs/model.md §2.1"
        written = [float(x) for x in m.group(1).split()]
        assert len(written) == len(coefficients)
        for w, c in zip(written, coefficients, strict=True):
            assert math.isclose(w, c, rel_tol=1e-5), (label, w, c)
    assert f"{100 * fit.max_error_in_rel:.1f} %" in text
    assert f"{100 * fit.max_error_out_rel:.1f} %" in text
    validity = _section_text("2.2")
    defaults = physics.bench_defaults()
    assert f"{1e3 * defaults['V0'] / defaults['S']:.2f} mm" in validity
    assert f"{physics.balance_pressure():.4e}".replace("e+0", "e") in validity


def test_paper_table_matches_the_reports():
    rows = {}
    for line in _section_text("6").splitlines():
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip().strip("|"))]  # "\|" is a pipe
        if len(cells) == 5 and cells[0]:
            rows[cells[0].split(" (")[0].replace("\\", "")] = cells[1:]
    laws = ("switching", "twisting", "linear", "continuous")
    for label, key in (("Energy", "energy"), ("Mean(|e_y|)", "mean_abs_error"), ("Std(u)", "std_u"),
                       ("Mean(alpha)", "mean_alpha")):
        for law, cell in zip(laws, rows[label], strict=True):
            expected = PAPER_TABLE[law][key]
            assert (cell == "-") if expected is None else math.isclose(float(cell), expected), (label, law, cell)


# ----------------------------------------------------------------------------------------------
# The README and docs/*.md as a new user follows them: links, anchors, commands and options
# ----------------------------------------------------------------------------------------------

DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\]\(([^)\s]+)\)")
#: A fenced block and its info string; ``text`` blocks are a program's output, not commands.
FENCE = re.compile(r"^```([^\n]*)\n(.*?)^```", re.M | re.S)
#: ``cosim WORD`` at the start of a piece of code or after a prompt, a pipe or an opening bracket.
COMMAND = re.compile(r"(?:^|(?<=[\s$(|]))cosim ([a-z][\w-]*)((?:[^\n`])*)")


def _anchors(path: Path) -> set[str]:
    """The anchors GitHub gives the headings of ``path``: lower case, punctuation dropped, spaces as
    hyphens, ``-1``, ``-2``... on repeats."""
    seen: dict[str, int] = {}
    for heading in re.findall(r"^#{1,6} (.*?)\s*$", path.read_text(encoding="utf-8"), re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.replace("`", "").lower()).replace(" ", "-")
        seen[slug + (f"-{seen[slug]}" if slug in seen else "")] = 0
        seen[slug] = seen.get(slug, 0) + 1
    return set(seen)


def test_anchors_are_github_s():
    assert "cosim-run-end-to-end-the-figures-and-memory" in _anchors(ROOT / "docs" / "performance.md")
    assert "82-or-the-paper-s-fig-1" not in _anchors(MODEL)  # a made-up one is not found


def test_every_relative_link_points_at_a_file_and_heading_that_exist():
    bad, checked = [], 0
    for doc in DOCUMENTS:
        text = doc.read_text(encoding="utf-8")
        for m in LINK.finditer(text):
            target, _, anchor = m.group(1).partition("#")
            if re.match(r"[a-z]+:", target):  # https:, mailto:
                continue
            checked += 1
            where = f"{doc.relative_to(ROOT)}:{text.count(chr(10), 0, m.start()) + 1}: {m.group(1)}"
            path = (doc.parent / target).resolve() if target else doc
            if not path.exists():
                bad.append(f"{where}: no such file")
            elif anchor and path.suffix == ".md" and anchor not in _anchors(path):
                bad.append(f"{where}: no such heading in {path.name}")
    assert checked > 20, "the search for links found almost none: is the pattern broken?"
    assert not bad, "links a reader cannot follow:\n" + "\n".join(bad)


def _code(text: str) -> list[tuple[int, str]]:
    """``(line, code)`` for every line of a fenced block (but output) and every inline code span."""
    found = []
    for m in FENCE.finditer(text):
        if m.group(1).strip() != "text":
            first = text.count("\n", 0, m.start(2)) + 1
            found += [(first + i, line) for i, line in enumerate(m.group(2).splitlines())]
    prose = FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), text)
    for m in re.finditer(r"`([^`\n]+)`", prose):
        found.append((prose.count("\n", 0, m.start()) + 1, m.group(1)))
    return found


def test_every_cosim_command_and_option_shown_exists():
    from cosim.cli import parser

    commands = next(a for a in parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
    bad, checked = [], 0
    for doc in DOCUMENTS:
        for line, code in _code(doc.read_text(encoding="utf-8")):
            for m in COMMAND.finditer(code):
                checked += 1
                where = f"{doc.relative_to(ROOT)}:{line}: cosim {m.group(1)}"
                if m.group(1) not in commands:
                    bad.append(f"{where}: no such command (known: {', '.join(commands)})")
                    continue
                known = {o for a in commands[m.group(1)]._actions for o in a.option_strings}
                bad += [f"{where}: no option {o}" for o in re.findall(r"(?<![\w-])--[a-z][\w-]*", m.group(2))
                        if o not in known]
    assert checked > 20, "the search for commands found almost none: is the pattern broken?"
    assert not bad, "commands the documents show that the command line does not have:\n" + "\n".join(bad)


# ----------------------------------------------------------------------------------------------
# Claims that hold elsewhere: no provenance that only one machine, one minute or one commit had
# ----------------------------------------------------------------------------------------------

#: "commit 70ec50e", "commits ea6a8f0": the word and a hash (hex, 7 to 40 digits).
COMMIT_WORD = re.compile(r"\bcommits?\s+[0-9a-f]{7,40}\b", re.I)
#: A bare or parenthesised abbreviated hash, "(f710896, in a worktree)": 7 to 40 lower-case hex
#: digits with at least one digit and one letter, standing alone. Not part of a longer word or
#: number, so a hex float (0x1.62e42ffp-1), a GUID's groups, a sha256 file name (64 digits), a
#: number in e-notation (1e10000) or a word of the letters a-f only (``defaced``) is not one.
HASH = re.compile(r"(?<![\w.:/+#-])(?!\d+e\d+(?![\w-]))(?=[0-9a-f]*\d)(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}(?![\w-])")
#: "load average 7 to 12", "load 1.1", "under load (average 5 to 14": a load figure.
LOAD = re.compile(r"\bload\s+average\b|\bload\s*\(?\s*(?:average\s+)?\d", re.I)
#: A time of day: "22:14 UTC", "17:25-17:45", "15:52 to 17:20", "at 22:03".
CLOCK = re.compile(r"\b\d{1,2}:\d\d(?::\d\d)?\s*UTC\b|\b\d{1,2}:\d\d\s*(?:-|to)\s*\d{1,2}:\d\d\b|\bat\s+\d{1,2}:\d\d\b")
#: A date given as when something was measured: "2026-12-16".
DATE = re.compile(r"\b(?:19|20)\d\d-[01]\d-[0-3]\d\b")
PROVENANCE = {"a commit": COMMIT_WORD, "a commit hash": HASH, "a load figure": LOAD, "a time of day": CLOCK,
              "a date": DATE}


def _provenance(text: str) -> list[tuple[int, str, str]]:
    """``(line, what, match)`` for every commit hash, load figure, time of day or date in ``text``."""
    found = set()
    for what, pattern in PROVENANCE.items():
        for m in pattern.finditer(text):
            found.add((text.count("\n", 0, m.start()) + 1, what, m.group(0)))
    return sorted(found)


def test_docs_state_no_commit_hashes_load_averages_or_clock_times():
    """A claim in the README or docs/*.md must hold on another machine and checkout: it names the
    command that measures it and the kind of machine, never a commit, the load of the minute or the
    time of day it was measured at (issue 23)."""
    flagged = ("commit 70ec50e; (f710896, in a worktree); before (040a9df) | after; load 1.1; "
               "load average 7 to 12; under load (average 5 to 14; 22:14 UTC; 2026-12-16 17:25-17:45; "
               "(15:52 to 17:20 UTC); at 22:03 (load")
    assert {what for _, what, _ in _provenance(flagged)} == set(PROVENANCE), "is a pattern broken?"
    assert len([m for _, what, m in _provenance(flagged) if what == "a commit hash"]) == 3
    spared = ("0x1.62e42ffp-1, 123e4567-e89b-12d3-a456-426614174000, sha256:" + "ab12" * 16 + ", "
              "defaced, 1e10000, 800 000 steps, 10.0.0.5:8786, ISO 6358-1:2013, walltime=\"02:00:00\", "
              "load_pid, the machine loaded by other jobs, the VM's load rising, `<hash>` folders")
    assert _provenance(spared) == [], _provenance(spared)
    bad = []
    for doc in DOCUMENTS:
        for line, what, match in _provenance(doc.read_text(encoding="utf-8")):
            bad.append(f"{doc.relative_to(ROOT)}:{line}: {what}: {match!r}")
    assert not bad, ("the documents give provenance that holds only on one machine, minute or commit (say what "
                     "was measured, by which command, on which kind of machine):\n" + "\n".join(bad))
