#!/usr/bin/env python3
"""Checks that the documentation holds together (python3, standard library only).

1. Every relative Markdown link in README.md, docs/*.md, train/README.md, sim/README.md and
   models/dfinenet-rt/MODEL_CARD.md points to a file or folder of the repository (tracked,
   or untracked but not ignored by git), and every `#anchor` into a Markdown file names one
   of its headings, with GitHub's anchor rules.
2. Every "design §N" citation in the repository's source, scripts, manifests and docs
   (*.rs, *.py, *.sh, *.toml, *.md, *.h, *.c, *.cpp) names a section of docs/design.md
   whose heading starts with "## N." — also when the citation is split across two comment
   lines, and for ranges such as "design.md §3–§5".

Prints each problem as file:line: message and exits 1 if there is any; else prints one
OK line.

    python3 scripts/check_docs.py
"""

from __future__ import annotations

import re
import subprocess
import sys
import unicodedata
from pathlib import Path
from urllib.parse import unquote

ROOT = Path(__file__).resolve().parent.parent
DESIGN = "docs/design.md"
LINKED_DOCS = ["README.md", "train/README.md", "sim/README.md", "models/dfinenet-rt/MODEL_CARD.md"]
CITING_SUFFIXES = (".rs", ".py", ".sh", ".toml", ".md", ".h", ".c", ".cpp")

FENCE = re.compile(r"^\s{0,3}(`{3,}|~{3,})")
HEADING = re.compile(r"^\s{0,3}(#{1,6})\s+(.*?)\s*#*\s*$")
INLINE_CODE = re.compile(r"(`+)(.+?)\1")
# [text](target "title") and ![alt](target); the text may hold one level of brackets.
INLINE_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*(<[^>]*>|[^\s()]*(?:\([^\s()]*\)[^\s()]*)*)(?:\s+[\"'(].*?[\"')])?\s*\)")
REFERENCE_DEF = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*(<[^>]*>|\S+)")
SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")
# "design §4", "design.md §3–§5", "design §8a"; whitespace may include a line break.
CITATION = re.compile(r"\bdesign(?:\.md)?\s*§\s*(\d+[a-z]?)(?:\s*[–-]\s*§?\s*(\d+[a-z]?))?")
SECTION = re.compile(r"^##\s+(\d+[a-z]?)\.\s")
COMMENT_PREFIX = re.compile(r"^\s*(?://[/!]?|/\*+|\*+/?|#+!?|--|;+|\"\"\"|''')?\s*")


def repo_files() -> set[str]:
    """Tracked files plus untracked ones git does not ignore (new docs not committed yet)."""
    out = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT, capture_output=True, check=True,
    ).stdout.decode("utf-8", "surrogateescape")
    return {p for p in out.split("\0") if p and (ROOT / p).exists()}


def repo_dirs(files: set[str]) -> set[str]:
    dirs = {""}
    for f in files:
        parts = f.split("/")[:-1]
        for i in range(1, len(parts) + 1):
            dirs.add("/".join(parts[:i]))
    return dirs


def github_anchor(heading: str) -> str:
    """The id GitHub gives a heading: rendered text, lower case, punctuation dropped
    (letters, digits, '_', '-' and spaces stay), spaces turned into '-'."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # links and images → their text
    text = re.sub(r"<[^>]+>", "", text)  # inline HTML
    text = text.replace("`", "")
    text = re.sub(r"(\*\*|__|\*|(?<!\w)_|_(?!\w))", "", text)  # emphasis markers
    text = text.strip().lower()
    kept = []
    for ch in text:
        cat = unicodedata.category(ch)
        if ch in "-_ " or cat[0] in "LN" or cat in ("Mn", "Mc", "Pc"):
            kept.append(ch)
    return "".join(kept).replace(" ", "-")


def markdown_lines(text: str):
    """(line number, line, inside a fenced code block) for every line."""
    fence = None
    for n, line in enumerate(text.splitlines(), 1):
        m = FENCE.match(line)
        if m:
            marker = m.group(1)
            if fence is None:
                fence = marker[0] * len(marker)
                yield n, line, True
                continue
            if marker[0] == fence[0] and len(marker) >= len(fence):
                fence = None
                yield n, line, True
                continue
        yield n, line, fence is not None


def anchors_of(path: Path, cache: dict[Path, set[str]]) -> set[str]:
    if path not in cache:
        seen: dict[str, int] = {}
        ids = set()
        for _, line, in_code in markdown_lines(path.read_text(encoding="utf-8")):
            if in_code:
                continue
            m = HEADING.match(line)
            if not m:
                continue
            base = github_anchor(m.group(2))
            k = seen.get(base, 0)
            seen[base] = k + 1
            ids.add(base if k == 0 else f"{base}-{k}")
        for m in re.finditer(r"<a\s+(?:name|id)=\"([^\"]+)\"", path.read_text(encoding="utf-8")):
            ids.add(m.group(1))
        cache[path] = ids
    return cache[path]


def check_links(doc: str, files: set[str], dirs: set[str], cache, problems: list[str]) -> int:
    path = ROOT / doc
    checked = 0
    for n, line, in_code in markdown_lines(path.read_text(encoding="utf-8")):
        if in_code:
            continue
        visible = INLINE_CODE.sub(lambda m: " " * len(m.group(0)), line)
        targets = [m.group(1) for m in INLINE_LINK.finditer(visible)]
        m = REFERENCE_DEF.match(visible)
        if m:
            targets.append(m.group(1))
        for raw in targets:
            target = raw[1:-1] if raw.startswith("<") and raw.endswith(">") else raw
            if not target or SCHEME.match(target) or target.startswith("//"):
                continue  # web links, mailto: — not ours to check
            checked += 1
            where = f"{doc}:{n}"
            file_part, _, anchor = target.partition("#")
            file_part = unquote(file_part)
            if file_part.startswith("/"):
                problems.append(f"{where}: link '{target}' is absolute; use a path relative to {doc}")
                continue
            if file_part:
                resolved = (path.parent / file_part).resolve()
                try:
                    rel = resolved.relative_to(ROOT).as_posix()
                except ValueError:
                    problems.append(f"{where}: link '{target}' leaves the repository")
                    continue
                if rel == ".":
                    rel = ""
                if rel not in files and rel not in dirs:
                    problems.append(f"{where}: link '{target}': no such file or folder in the repository ({rel})")
                    continue
            else:
                resolved, rel = path, doc
            if anchor and rel.endswith(".md"):
                if unquote(anchor).lower() not in anchors_of(resolved, cache):
                    problems.append(f"{where}: link '{target}': {rel} has no heading with anchor '#{anchor}'")
    return checked


def design_sections(problems: list[str]) -> set[str]:
    path = ROOT / DESIGN
    if not path.exists():
        problems.append(f"{DESIGN}:1: missing")
        return set()
    sections = set()
    for _, line, in_code in markdown_lines(path.read_text(encoding="utf-8")):
        m = SECTION.match(line)
        if m and not in_code:
            sections.add(m.group(1))
    return sections


def expand(first: str, last: str | None) -> list[str]:
    """A citation's sections: '3'..'5' → 3, 4, 5; a single one, or lettered, as written."""
    if last is None:
        return [first]
    if first.isdigit() and last.isdigit() and int(first) < int(last) <= int(first) + 20:
        return [str(k) for k in range(int(first), int(last) + 1)]
    return [first, last]


def check_citations(files: set[str], sections: set[str], problems: list[str]) -> int:
    count = 0
    for rel in sorted(f for f in files if f.endswith(CITING_SUFFIXES)):
        if rel == "scripts/check_docs.py":
            continue  # its own docstring shows the pattern
        try:
            lines = (ROOT / rel).read_text(encoding="utf-8").splitlines()
        except (UnicodeDecodeError, OSError):
            continue
        # Join the lines without their comment markers, so that a citation broken over two
        # comment lines ("(design\n//! §8)") is still one match; remember where lines start.
        starts, parts, offset = [], [], 0
        for line in lines:
            stripped = COMMENT_PREFIX.sub("", line, count=1)
            starts.append(offset)
            parts.append(stripped)
            offset += len(stripped) + 1
        joined = "\n".join(parts)
        for m in CITATION.finditer(joined):
            count += 1
            line_no = next(i for i in range(len(starts) - 1, -1, -1) if starts[i] <= m.start()) + 1
            for sec in expand(m.group(1), m.group(2)):
                if sec not in sections:
                    problems.append(
                        f"{rel}:{line_no}: cites design §{sec}, but {DESIGN} has no section '## {sec}.'"
                    )
    return count


def main() -> int:
    problems: list[str] = []
    files = repo_files()
    dirs = repo_dirs(files)
    docs = [d for d in LINKED_DOCS if (ROOT / d).exists()]
    docs += sorted(f for f in files if f.startswith("docs/") and f.endswith(".md") and f.count("/") == 1)
    for d in LINKED_DOCS:
        if d not in docs:
            problems.append(f"{d}:1: missing")
    cache: dict[Path, set[str]] = {}
    links = sum(check_links(d, files, dirs, cache, problems) for d in docs)
    sections = design_sections(problems)
    citations = check_citations(files, sections, problems)
    for p in problems:
        print(p)
    if problems:
        print(f"check_docs: {len(problems)} problem(s)", file=sys.stderr)
        return 1
    print(
        f"check_docs: OK — {links} relative links in {len(docs)} Markdown files resolve; "
        f"{citations} design § citations name existing sections of {DESIGN} ({len(sections)} sections)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
