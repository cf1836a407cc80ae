"""The repository explains itself: links resolve, "§" references land in docs/design.md, and the
generated results tables equal the committed evidence they are built from."""

import json
import re
import shutil
from pathlib import Path

import pytest

from rollrl.errors import InvalidInputError
from rollrl.evaluation import report

ROOT = Path(__file__).resolve().parents[1]
DESIGN = ROOT / "docs" / "design.md"

_SKIP_DIRS = {".git", ".venv", "runs", "__pycache__", ".pytest_cache", ".ruff_cache",
              "node_modules", "build", "dist"}
_TEXT_SUFFIXES = {".py", ".md", ".yaml", ".yml", ".toml", ".txt", ".sh", ".cfg", ".ini"}


def _files(root: Path, suffixes: set[str]) -> list[Path]:
    out = []
    for path in root.rglob("*"):
        rel = path.relative_to(root).parts
        if any(p in _SKIP_DIRS or p.endswith(".egg-info") for p in rel[:-1]):
            continue
        if path.is_file() and path.suffix in suffixes:
            out.append(path)
    return sorted(out)


# -- markdown links ------------------------------------------------------------------------------

_FENCE = re.compile(r"^```.*?^```", re.DOTALL | re.MULTILINE)
_CODE = re.compile(r"`[^`\n]*`")
_LINK = re.compile(r"!?\[[^\]\n]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
_HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*#*\s*$", re.MULTILINE)


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*_]|<[^>]+>", "", heading).strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = _FENCE.sub("", path.read_text())
    return {_slug(h) for h in _HEADING.findall(text)}


def broken_links(root: Path) -> list[str]:
    """'FILE: target' for each relative link (or anchor) of a markdown file that resolves to
    nothing."""
    broken = []
    for md in _files(root, {".md"}):
        text = _CODE.sub("", _FENCE.sub("", md.read_text()))
        for target in _LINK.findall(text):
            if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto:, ...
                continue
            path_part, _, anchor = target.partition("#")
            dest = (md.parent / path_part).resolve() if path_part else md
            if not dest.exists():
                broken.append(f"{md.relative_to(root)}: {target}")
            elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
                broken.append(f"{md.relative_to(root)}: {target} (no such heading)")
    return broken


# -- "§" references ------------------------------------------------------------------------------

_REF = re.compile(r"§\s*(?P<num>\d+(?:\.\d+)*)(?:\s*[–-]\s*(?P<end>\d+(?:\.\d+)*))?")
# The rest of a chain such as "§3.1, §3.2 and " before the reference being classified.
_CHAIN_TAIL = re.compile(r"(?:§\s*[\w.–-]+[\s,;/]*(?:and\s+|or\s+)?)+$")
_DESIGN_ANCHOR = re.compile(r"design\.md\)?\s*$")
_SEED_ANCHOR = re.compile(r"seed\s+(?P<seed>\d{3})[\s,;]*(?:eqs?\.\s*[\d–, ]+)?$", re.IGNORECASE)
_YEAR_ANCHOR = re.compile(r"\b(?:1[89]|20)\d\d[a-z]?[\s,;]*$")


def design_sections(path: Path = DESIGN) -> set[str]:
    """The numbers of the numbered headings of docs/design.md ("3.2" for "### 3.2 ...")."""
    text = _FENCE.sub("", path.read_text())
    return {m.group(1) for m in re.finditer(r"^#{1,6}\s+(\d+(?:\.\d+)*)\.?\s", text, re.M)}


def _sources(path: Path = DESIGN) -> tuple[set[str], set[str]]:
    """The seeds listed in design.md's sources table, and the author names cited there."""
    text = path.read_text()
    table = text[text.index("## 6. Sources"):]
    seeds = set(re.findall(r"^\| seed (\d{3}) \|", table, re.M))
    names = set(re.findall(r"^\| ([A-Z][a-z]+)", table, re.M)) | {"Kiss", "Cui", "Dai"}
    return seeds, names


def _names_source(author: re.Pattern, prefix: str) -> bool:
    """Whether a cited author is named in the clause just before a reference: no other "§" and
    no sentence end between the name and the reference."""
    hits = list(author.finditer(prefix))
    if not hits:
        return False
    rest = prefix[hits[-1].end():]
    return "§" not in rest and not re.search(r"[.!?]\s", rest)


def unresolved_references(root: Path, design: Path = DESIGN) -> list[str]:
    """'FILE:LINE: reference (why)' for each "§" reference that resolves to nothing.

    A reference whose text just before it names a source is that source's: "seed 002 §2.1.3"
    (the seed must be listed in design.md's sources), "Murray, Li & Sastry 1994, §5.2" (a dated
    citation), or one in a clause naming a cited author ("Kiss's Example 5 (§2.1.6)").
    Every other reference with an arabic number ("docs/design.md §3.2", "the §3.2 model") is
    design.md's and must be the number of one of its headings; "§3.6–3.7" checks both ends.
    """
    sections = design_sections(design)
    seeds, names = _sources(design)
    author = re.compile(r"\b(?:" + "|".join(sorted(names)) + r")\b")
    bad = []
    for path in _files(root, _TEXT_SUFFIXES):
        if path == Path(__file__).resolve():  # its fixtures are wrong on purpose
            continue
        text = path.read_text(errors="replace")
        for m in _REF.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            where = f"{path.relative_to(root)}:{line}: {m.group(0)}"
            prefix = _CHAIN_TAIL.sub("", text[max(0, m.start() - 160):m.start()])
            prefix = re.sub(r"[\s(\[:#\"'*]+$", "", prefix)
            if _DESIGN_ANCHOR.search(prefix):
                pass
            elif seed := _SEED_ANCHOR.search(prefix):
                if seed["seed"] not in seeds:
                    bad.append(f"{where} (seed {seed['seed']} is not in design.md's sources)")
                continue
            elif _YEAR_ANCHOR.search(prefix) or _names_source(author, prefix[-120:]):
                continue
            for num in filter(None, (m["num"], m["end"])):
                if num not in sections:
                    bad.append(f"{where} (docs/design.md has no heading {num})")
    return bad


# -- the tests -----------------------------------------------------------------------------------

def test_every_relative_link_in_the_markdown_files_resolves():
    assert broken_links(ROOT) == []


def test_every_section_reference_resolves_to_a_heading_of_the_design():
    assert unresolved_references(ROOT) == []


def test_design_keeps_the_section_numbers_the_code_cites():
    expected = {"1", "2", "3", "4", "5", "6", "7"} | {f"3.{i}" for i in range(1, 10)} | \
        {"5.1", "5.2"}
    assert expected <= design_sections()


def test_no_reference_points_outside_the_repository():
    # Built from parts so that this file does not match itself.
    patterns = ["DESI" + "GN §", "DESI" + "GN.md", "shared/" + "notes", "../" + "shared"]
    hits = [f"{p.relative_to(ROOT)}: {pat}" for p in _files(ROOT, _TEXT_SUFFIXES)
            for pat in patterns if pat in p.read_text(errors="replace")]
    assert hits == []


def test_the_checkers_find_what_is_broken(tmp_path):
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "design.md").write_text(
        "# d\n\n## 1. One\n\n### 1.2 Two\n\n## 6. Sources\n\n| cited as | work |\n|---|---|\n"
        "| seed 000 | a paper |\n| Wahba 1990 | a book |\n")
    (tmp_path / "README.md").write_text(
        "[ok](docs/design.md) [anchor](docs/design.md#12-two) [gone](docs/missing.md) "
        "[bad anchor](#nowhere) `[code](not/checked.md)` [web](https://example.org)\n")
    (tmp_path / "a.py").write_text(
        '"""See docs/design.md §1.2, §1.3 and §1.\n\nAlso the §9 model, seed 000 §4.4, seed 005 '
        '§1, Wahba 1990, §7.7. Then §1.2–1.9."""\n')
    assert broken_links(tmp_path) == ["README.md: docs/missing.md",
                                      "README.md: #nowhere (no such heading)"]
    assert unresolved_references(tmp_path, docs / "design.md") == [
        "a.py:1: §1.3 (docs/design.md has no heading 1.3)",
        "a.py:3: §9 (docs/design.md has no heading 9)",
        "a.py:3: §1 (seed 005 is not in design.md's sources)",
        "a.py:3: §1.2–1.9 (docs/design.md has no heading 1.9)",
    ]


def test_the_committed_tables_equal_what_the_report_command_prints():
    assert report.check(ROOT) == []


def _copy_evidence(tmp_path: Path) -> Path:
    """The markdown files and every results.json / metrics.csv of the repo under tmp_path."""
    for file in report.TABLE_FILES:
        (tmp_path / file).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / file, tmp_path / file)
    for pattern in ("**/results.json", "**/metrics.csv"):
        for src in (ROOT / "checkpoints").glob(pattern):
            dest = tmp_path / src.relative_to(ROOT)
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(src, dest)
    return tmp_path


def test_the_report_finds_a_figure_that_drifted_from_its_evidence(tmp_path):
    root = _copy_evidence(tmp_path)
    assert report.check(root) == []
    # A figure edited by hand in the markdown ...
    results_md = root / "docs" / "results.md"
    text = results_md.read_text()
    row = "| agent | 0.585 |"
    assert text.count(row) == 1
    results_md.write_text(text.replace(row, "| agent | 0.600 |"))
    assert report.check(root) == ["docs/results.md: polyroll-test"]
    results_md.write_text(text)
    # ... or evidence that changed under a committed table.
    path = root / "checkpoints" / "plateball-seed0" / "eval-plateball-test" / "results.json"
    results = json.loads(path.read_text())
    results["contenders"]["agent"]["success_rate"] = 0.995
    path.write_text(json.dumps(results))
    assert report.check(root) == ["README.md: headline", "docs/results.md: plateball-test"]
    # --write brings them back in line.
    assert report.main(["--root", str(root), "--write"]) == 0
    assert report.check(root) == []
    assert "| agent | 0.995 |" in results_md.read_text()


def test_the_report_command_prints_every_table(capsys):
    assert report.main(["--root", str(ROOT)]) == 0
    out = capsys.readouterr().out
    for name, body in report.build_tables(ROOT).items():
        assert f"## {name}\n\n{body}\n" in out


def test_sample_std_over_seeds_is_numpys_ddof_1():
    # 0.880 and 0.855: mean 0.8675 (0.86749… in floating point), sample std
    # |0.880 − 0.855|/√2 = 0.0177 (ddof 0 would give 0.0125).
    assert report._mean_std([0.880, 0.855]) == \
        f"{(0.880 + 0.855) / 2:.3f} ± {0.025 / 2 ** 0.5:.3f}"
    with pytest.raises(InvalidInputError, match="at least two"):
        report._mean_std([0.9])


def test_markers_and_claims_are_validated(tmp_path):
    with pytest.raises(InvalidInputError, match="report:headline"):
        report.replace_tables("no markers here\n", {"headline": "x"}, ["headline"], "README.md")
    text = "<!-- report:other -->\nx\n<!-- /report:other -->\n"
    with pytest.raises(InvalidInputError, match="does not own"):
        report.replace_tables(text, {}, [], "README.md")
    ev = report._Evidence(ROOT)
    with pytest.raises(InvalidInputError, match="seed is 0, the row claims 5"):
        ev.contender("ablations/plateroll-mixed-seed0", "eval-plateroll-test-stochastic-seed0",
                     seed=5)
    with pytest.raises(InvalidInputError, match="'planner' is not in"):
        ev.contender("plateroll-seed0", "eval-plateroll-test", "planner")
    with pytest.raises(InvalidInputError, match="does not exist"):
        report._Evidence(tmp_path).results("plateroll-seed0", "eval-plateroll-test")
