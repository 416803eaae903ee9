"""The hand-written results pages (docs/results/**/README.md) against the machine-written files beside them: every
wall time a table row or a paragraph quotes for one study folder is that folder's results.json `wall_clock_s` or
its stages.json total, and every k/n count in a table row that links a folder is one of that folder's counts.
Where a page quotes something else on purpose, the exception is listed below with the reason; nothing is skipped
wholesale."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

RESULTS = Path(__file__).parents[1] / "docs" / "results"
PAGES = sorted(RESULTS.rglob("README.md"))
LINK = re.compile(r"\[([\w.-]+)/\]\(\1/(?:results\.md)?\)")
# A range's end ("8-10 min a seed") is a per-seed estimate, not a study's time: the lookbehind leaves it out.
MINUTES = re.compile(r"(?<![\d.-])(\d+(?:\.\d+)?) min\b")
PROSE_WALL = re.compile(r"(?<![\d.-])(\d+(?:\.\d+)?) min (?:of )?wall clock")
NAMED = re.compile(r"\(([\w-]+)/[),]|\[([\w-]+)/\]")
COUNT = re.compile(r"(?<![\d.])(\d+)/(\d+)(?![\d.])")

# (page, folder, quoted minutes): why the quote is not the folder's wall_clock_s or stages.json total.
WALL_EXCEPTIONS = {
    ("tasks", "shelf-move-every-demo-6", "24.1"): "seeds 0-2 are shelf-move-every-demo's study, copied in",
    ("tasks", "shelf", "36"): "the page's estimate of the study alone, uncontended (from its seeds 0-1's stages)",
}
# (page, folder, "k/n"): a count in the folder's row that is another study's, as the row says.
COUNT_EXCEPTIONS = {
    ("tasks", "shelf-move-every-demo", "53/54"): "'not adopted against the committed 53/54': shelf/'s",
    ("tasks", "shelf-tilt-jitter-9", "18/18"): "'from 18/18': its pair, shelf/'s seed 0",
    ("tasks", "shelf-move-every-demo-6", "51/54"): "seeds 0-2 pooled (the file pools all six)",
    ("tasks", "shelf-move-every-demo-6", "54/54"): "seeds 0-2 pooled, held-out poses (the file pools all six)",
    ("varied", "varied-mirror-redraw-e30", "111/144"): "its pair, varied-mirror-redraw's seed 0",
    ("varied", "varied-mirror-128px", "101/144"): "its pair, varied-mirror's seed 0",
    ("varied", "varied-mirror-down-linear-from-zero", "113/144"): "its pair, varied-mirror-down-input's seed 0",
    ("varied", "varied-distractors-1-4", "144/144"): "its pair, varied-down-linear-redraw's seed 0",
    ("varied", "varied-tilt-jitter-12-trials-6", "855/864"): "'against 855/864': varied-redraw-trials-6's seeds 0-1",
    ("varied", "varied-members-2-20", "427/432"): "'one run a seed': varied-redraw-16-20's 20-minute shard",
    # the rows of the 6-trial study's trials 0-1 (the paper's 2 trials) count a subset the file does not pool
    ("varied", "varied-members-2-trials-6", "17/18"): "trials 0-1 of 6",
    ("varied", "varied-members-2-trials-6", "16/18"): "trials 0-1 of 6",
    ("varied", "varied-members-2-trials-6", "52/54"): "trials 0-1 of 6",
    ("varied", "varied-members-2-trials-6", "430/432"): "trials 0-1 of 6",
    ("tasks", "shelf-epochs30", "18/18"): "'from 18/18': its pair, shelf/'s seed 0",
    ("tasks", "shelf-down-input", "18/18"): "'from 18/18': its pair, shelf/'s seed 0",
    ("tasks", "shelf-down-quadratic", "18/18"): "'from 18, 18': its pair, shelf/'s seeds 0-1",
}


def _counts(folder: Path) -> set[str]:
    """Every k/n results.json holds: per seed and pooled, per pose set, condition set and condition."""
    found: set[str] = set()

    def walk(node: object) -> None:
        if isinstance(node, dict):
            if "successes" in node and "trials" in node:
                found.add(f"{node['successes']}/{node['trials']}")
            for value in node.values():
                walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)

    walk(json.loads((folder / "results.json").read_text()).get("rows", []))
    return found


def _minutes(folder: Path) -> dict[str, float]:
    """The times a page may quote for a folder in [min]: results.json's wall clock, stages.json's total."""
    results = json.loads((folder / "results.json").read_text())
    times = {"stages.json total": sum(json.loads((folder / "stages.json").read_text()).values()) / 60}
    if results.get("wall_clock_s") is not None:
        times["wall_clock_s"] = results["wall_clock_s"] / 60
    return times


def _rows(page: Path) -> list[tuple[str, str]]:
    """(folder, row) for each table row that links a study folder or says it is the folder above's."""
    rows, folder = [], None
    for line in page.read_text().splitlines():
        if not line.startswith("|"):
            folder = None
            continue
        linked = LINK.findall(line)
        folder = linked[-1] if linked else folder if "(the same folder" in line else None
        if folder and (page.parent / folder / "results.json").exists():
            rows.append((folder, line))
    return rows


def _agrees(quoted: str, minutes: float) -> bool:
    decimals = len(quoted.split(".")[1]) if "." in quoted else 0
    return round(minutes, decimals) == float(quoted)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.parent.name)
def test_every_count_in_a_folder_row_is_one_of_the_folders_counts(page: Path) -> None:
    wrong = []
    for folder, row in _rows(page):
        # the verdict tools/verdicts.py wrote into the row quotes points, not counts
        have = _counts(page.parent / folder)
        for k, n in COUNT.findall(row):
            count = f"{k}/{n}"
            if count not in have and (page.parent.name, folder, count) not in COUNT_EXCEPTIONS:
                wrong.append(f"{folder}: {count}")
    assert not wrong, f"{page.parent.name}/README.md quotes counts its folders do not hold: {wrong}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.parent.name)
def test_every_wall_time_in_a_folder_row_is_the_folders(page: Path) -> None:
    wrong = []
    for folder, row in _rows(page):
        times = _minutes(page.parent / folder)
        for quoted in MINUTES.findall(row):
            if (page.parent.name, folder, quoted) in WALL_EXCEPTIONS:
                continue
            if not any(_agrees(quoted, m) for m in times.values()):
                shown = ", ".join(f"{k} {m:.1f}" for k, m in times.items())
                wrong.append(f"{folder}: {quoted} min ({shown})")
    assert not wrong, f"{page.parent.name}/README.md quotes wall times its folders' files do not say: {wrong}"


# (page, folder, quoted minutes) of a paragraph's "N min (of) wall clock": why it is not the folder's files' time.
PROSE_EXCEPTIONS = {
    ("varied", "varied-input-norm-seed2", "15.1"): "seed 2's study without the recording, before wall_clock_s was kept",
    (
        "varied",
        "varied-mirror",
        "41.5",
    ): "the first run's; the folder's wall_clock_s is its resume for the held-out set",
    ("varied", "varied-members-2-20", "5"): "one seed's four deployments, two at a time, not the study's",
    ("varied", "varied-mirror-redraw", "44.3"): "before wall_clock_s was kept; the stages add up each worker's tasks",
}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.parent.name)
def test_every_wall_clock_a_paragraph_quotes_for_its_one_folder_is_the_folders(page: Path) -> None:
    """A paragraph that names one study folder, or goes on from one that did (it starts with no heading, bold or
    bullet of its own), and quotes "N min of wall clock" quotes that folder's time."""
    wrong, folder = [], None
    for paragraph in re.split(r"\n\s*\n|\n(?=- )", page.read_text()):
        folders = {a or b for a, b in NAMED.findall(paragraph)}
        folders = {f for f in folders if (page.parent / f / "results.json").exists()}
        goes_on = not folders and not paragraph.lstrip().startswith(("#", "*", "- "))
        folder = next(iter(folders)) if len(folders) == 1 else folder if goes_on else None
        if folder is None:
            continue
        times = _minutes(page.parent / folder)
        for quoted in PROSE_WALL.findall(paragraph):
            if (page.parent.name, folder, quoted) not in PROSE_EXCEPTIONS and not any(
                _agrees(quoted, m) for m in times.values()
            ):
                wrong.append(f"{folder}: {quoted} min ({', '.join(f'{k} {m:.1f}' for k, m in times.items())})")
    assert not wrong, f"{page.parent.name}/README.md quotes wall clocks its folders' files do not say: {wrong}"
