"""The repository stands on its own: every document it cites is in it, every cited section
of the design record is a heading there, and no tracked text points outside the
repository or labels work by anything but date and commit (design §11)."""
import os
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DESIGN = ROOT / "docs" / "design.md"
TEXT = (".py", ".md", ".toml", ".cff", ".txt", ".cfg", ".yml", ".yaml", "")
THIS = "tests/test_docs.py"                  # names the forbidden words in order to find them

# a cited file of the repository, with an optional anchor: docs/tuning.md#discount
FILE = re.compile(r"(?<![\w/.-])((?:docs|benchmarks|examples|tests|snnrl)/[\w/.-]*\w\.(?:md|py|gif|png|cff|toml))"
                  r"(#[a-z0-9_-]+)?")
# "design §4", "design §2.4", "design §5, §6", "design §§7-8" is not used
DESIGN_CITE = re.compile(r"design(?:\.md)? §(\d+(?:\.\d+)*)((?:(?:,| and| or) §\d+(?:\.\d+)*)*)")
HEADING = re.compile(r"^#+ (\d+(?:\.\d+)*)[. ]", re.M)
FORBIDDEN = {
    "a file outside the repository": re.compile(r"\bSPEC\b|STYLE\.md|\.\./shared"),
    "an absolute path of a machine": re.compile(r"(?<![\w.])/(?:work|tmp|root|home|Users)/"),
    "work labelled by an internal number": re.compile(r"\b(?:issue|stop|session)s? #?\d+", re.I),
}


def tracked_files():
    """The repository's tracked text files (every file under ROOT but results/ and caches
    when this is not a git checkout)."""
    try:
        names = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                               check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        names = [str(p.relative_to(ROOT)) for p in ROOT.rglob("*") if p.is_file()
                 and not {"results", ".git", "__pycache__", ".pytest_cache"} & set(p.parts)]
    names = [n for n in names if (ROOT / n).is_file() and os.path.splitext(n)[1] in TEXT]
    assert names, "no tracked files found"
    return {n: (ROOT / n).read_text(encoding="utf-8", errors="replace") for n in names}


FILES = tracked_files()


def slug(heading):
    """GitHub's anchor of a Markdown heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def anchors(path):
    text = (ROOT / path).read_text(encoding="utf-8")
    return {slug(m.group(1)) for m in re.finditer(r"^#+ (.+)$", text, re.M)}


def design_sections():
    return set(HEADING.findall(DESIGN.read_text(encoding="utf-8")))


def test_the_design_record_is_numbered():
    sections = design_sections()
    assert {str(n) for n in range(1, 15)} <= sections
    assert {f"2.{n}" for n in range(1, 11)} <= sections


def test_every_cited_file_exists_and_every_anchor_is_a_heading():
    missing, bad_anchor = [], []
    for name, text in FILES.items():
        for m in FILE.finditer(text):
            path, anchor = m.group(1), m.group(2)
            if not (ROOT / path).exists():
                missing.append(f"{name}: {path}")
            elif anchor and path.endswith(".md") and anchor[1:] not in anchors(path):
                bad_anchor.append(f"{name}: {path}{anchor}")
    assert not missing, "cited files that are not in the repository:\n" + "\n".join(missing)
    assert not bad_anchor, "cited anchors that are no heading:\n" + "\n".join(bad_anchor)


def test_every_cited_design_section_is_a_heading():
    sections, unknown, count = design_sections(), [], 0
    for name, text in FILES.items():
        for m in DESIGN_CITE.finditer(text):
            cited = [m.group(1)] + re.findall(r"§(\d+(?:\.\d+)*)", m.group(2))
            count += len(cited)
            unknown += [f"{name}: design §{c}" for c in cited if c not in sections]
    assert count > 50, "the code should cite the design record"
    assert not unknown, "citations of sections the design record does not have:\n" + "\n".join(unknown)


@pytest.mark.parametrize("what", sorted(FORBIDDEN))
def test_no_tracked_text_points_outside(what):
    pattern, found = FORBIDDEN[what], []
    for name, text in FILES.items():
        if name == THIS:
            continue
        for number, line in enumerate(text.splitlines(), 1):
            if pattern.search(line):
                found.append(f"{name}:{number}: {line.strip()[:100]}")
    assert not found, f"tracked text naming {what}:\n" + "\n".join(found)


def test_the_checks_catch_what_they_are_for():
    assert DESIGN_CITE.search("see design §2.4 and §7").groups() == ("2.4", " and §7")
    assert FORBIDDEN["a file outside the repository"].search("(SPEC §5)")
    assert FORBIDDEN["an absolute path of a machine"].search("python /tmp/x/run.py")
    assert not FORBIDDEN["an absolute path of a machine"].search("--out /proc/x, results/tmp/")
    assert FORBIDDEN["work labelled by an internal number"].search("as stop 11 counted")
    assert not FORBIDDEN["work labelled by an internal number"].search("an issue of scale")
    assert slug("Full default run") == "full-default-run"
    assert slug("2.4 The reach goal (Algorithm 1)") == "24-the-reach-goal-algorithm-1"


def test_readme_lists_every_module():
    """README's Files names every module of the package, in its folder (design §11)."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    files = readme.split("## Files", 1)[1]
    modules = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "snnrl").rglob("*.py")
                     if p.name != "__init__.py" or p.parent.name == "snnrl")   # not the folders' empty ones
    assert len(modules) > 20
    missing = [m for m in modules if m not in files]
    assert not missing, "modules README's Files does not list: " + ", ".join(missing)
