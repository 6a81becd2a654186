"""docs/decisions/README.md lists every decision record in the folder, each with a status."""

from __future__ import annotations

import re
from pathlib import Path

DECISIONS = Path(__file__).resolve().parents[1] / "docs" / "decisions"
INDEX = DECISIONS / "README.md"

#: A record's file name: three digits, a dash, a title.
RECORD = re.compile(r"^(\d{3})-[a-z0-9-]+\.md$")
#: An index row: `| [NNN](NNN-title.md) | status | what it decided |`.
ROW = re.compile(r"^\|\s*\[(\d{3})\]\(([^)]+)\)\s*\|([^|]*)\|([^|]*)\|\s*$")
#: One part of a status; a status is one or more, joined by "; ".
STATUS_PART = re.compile(r"^(accepted|proposed|amended in place|superseded by (\d{3})|amended by (\d{3}(?:, \d{3})*))$")


def records_in_folder() -> dict[str, str]:
    """The records' numbers and file names, as the folder holds them."""
    found = {}
    for path in sorted(DECISIONS.glob("*.md")):
        match = RECORD.match(path.name)
        if match:
            found[match.group(1)] = path.name
    return found


def index_rows(text: str) -> list[tuple[str, str, str, str]]:
    """(number, link, status, summary) of each record row of the index."""
    rows = []
    for line in text.splitlines():
        match = ROW.match(line.strip())
        if match:
            number, link, status, summary = (part.strip() for part in match.groups())
            rows.append((number, link, status, summary))
    return rows


def status_problems(number: str, status: str, known: set[str]) -> list[str]:
    """Why a row's status is not one of the index's kinds, or names a record that does not exist."""
    if not status:
        return [f"{number} has no status"]
    problems = []
    for part in status.split("; "):
        match = STATUS_PART.match(part)
        if not match:
            problems.append(f"{number}: {part!r} is not a status (accepted, proposed, amended by NNN, ...)")
            continue
        named = [other for other in ([match.group(2)] if match.group(2) else (match.group(3) or "").split(", ")) if other]
        problems += [f"{number}'s status names {other}, which is not a record" for other in named if other not in known]
        problems += [f"{number}'s status names {other}, which is not a later record" for other in named if other <= number]
    return problems


def index_problems(text: str, records: dict[str, str]) -> list[str]:
    """Every way the index and the folder disagree."""
    rows = index_rows(text)
    listed = [number for number, *_ in rows]
    problems = [f"{number} ({name}) is not in the index" for number, name in records.items() if number not in listed]
    problems += [f"{number} is listed twice" for number in sorted(set(listed)) if listed.count(number) > 1]
    for number, link, status, summary in rows:
        if number not in records:
            problems.append(f"the index lists {number}, which is not a record in the folder")
        elif link != records[number]:
            problems.append(f"{number} links to {link}, the record is {records[number]}")
        problems += status_problems(number, status, set(records))
        if not summary:
            problems.append(f"{number} does not say what it decided")
    return problems


def test_every_record_in_the_folder_is_in_the_index_with_a_status_and_what_it_decided():
    records = records_in_folder()
    assert len(records) >= 22
    assert index_problems(INDEX.read_text(encoding="utf-8"), records) == []


def test_a_record_missing_from_the_index_is_found():
    records = {"001": "001-a.md", "002": "002-b.md"}
    text = "| [001](001-a.md) | accepted | a |\n"
    assert index_problems(text, records) == ["002 (002-b.md) is not in the index"]


def test_a_row_without_a_status_or_with_an_unknown_one_is_found():
    records = {"001": "001-a.md", "002": "002-b.md"}
    text = "| [001](001-a.md) |  | a |\n| [002](002-b.md) | fine | b |\n"
    assert index_problems(text, records) == [
        "001 has no status",
        "002: 'fine' is not a status (accepted, proposed, amended by NNN, ...)",
    ]


def test_a_row_naming_a_record_that_does_not_exist_is_found():
    records = {"001": "001-a.md"}
    text = "| [001](001-a.md) | superseded by 009 | a |\n| [007](007-gone.md) | accepted | b |\n"
    assert index_problems(text, records) == [
        "001's status names 009, which is not a record",
        "the index lists 007, which is not a record in the folder",
    ]


def test_a_record_changed_by_itself_or_an_earlier_one_is_found():
    records = {"001": "001-a.md", "002": "002-b.md"}
    text = "| [001](001-a.md) | accepted | a |\n| [002](002-b.md) | superseded by 001 | b |\n"
    assert index_problems(text, records) == ["002's status names 001, which is not a later record"]


def test_statuses_that_name_records_and_several_parts_are_read():
    records = {"001": "001-a.md", "002": "002-b.md", "003": "003-c.md"}
    text = (
        "| [001](001-a.md) | amended by 002, 003 | a |\n"
        "| [002](002-b.md) | superseded by 003 | b |\n"
        "| [003](003-c.md) | accepted; amended in place | c |\n"
    )
    assert index_problems(text, records) == []
