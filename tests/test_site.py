"""Issue 19: ``taskexp site`` writes one self-contained HTML page of the learning tables, claims and figures."""

from __future__ import annotations

import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import matplotlib.pyplot as plt
import pytest

from claims_helpers import add_runs, spread, successes
from taskexp.storage import Database


class Page(HTMLParser):
    """Every element's attributes, the table cells per table and every id."""

    def __init__(self) -> None:
        super().__init__()
        self.elements: list[tuple[str, dict]] = []
        self.ids: set[str] = set()
        self.tables: dict[str, list[dict]] = {}  # table id -> its body cells' attributes (with "href" of a link)
        self._table: str | None = None
        self._cell: dict | None = None

    def handle_starttag(self, tag, attrs):
        attributes = {k: v or "" for k, v in attrs}
        self.elements.append((tag, attributes))
        if "id" in attributes:
            assert attributes["id"] not in self.ids, f"duplicate id {attributes['id']}"
            self.ids.add(attributes["id"])
        if tag == "table":
            self._table = attributes.get("id")
            if self._table:
                self.tables[self._table] = []
        elif tag == "td" and self._table:
            self._cell = dict(attributes)
            self.tables[self._table].append(self._cell)
        elif tag == "a" and self._cell is not None:
            self._cell["href"] = attributes.get("href", "")

    def handle_endtag(self, tag):
        if tag == "table":
            self._table = None
        elif tag == "td":
            self._cell = None


@pytest.fixture
def site_dbs(tmp_path):
    runs = Database(str(tmp_path / "planar.sqlite"))
    add_runs(runs, "planar-reach", "taas", 1.0, 0.0, performance=spread(82.8, 6, 10.0), success=successes(6, 6),
             norm=spread(1.06, 6, 0.03))
    add_runs(runs, "planar-reach", "taas", 1.0, 50.0, performance=spread(40.0, 6, 3.0), success=successes(2, 6))
    add_runs(runs, "planar-reach", "taas", 0.3, 0.0, performance=spread(50.0, 3, 3.0))  # 3 seeds: not judged
    add_runs(runs, "planar-reach", "ppo", 1.0, None, performance=spread(80.0, 6, 5.0), success=successes(6, 6))
    shelf = Database(str(tmp_path / "tiago_shelf.sqlite"))
    for method in ("ppo", "rrl", "tsb"):
        add_runs(shelf, "tiago-shelf", method, 1.0, None, performance=spread(30.0, 5, 2.0),
                 bias_init="well-informed" if method == "tsb" else None)
    figures = tmp_path / "figures"
    figures.mkdir()
    figure, axes = plt.subplots(figsize=(16, 3), dpi=100)  # 1600 px wide: downscaled when embedded
    axes.plot([0, 1], [0, 1])
    figure.savefig(figures / "fig5_4_shelf_curves.png")
    plt.close(figure)
    return [runs.url, shelf.url], figures


def _site(cli, site_dbs, tmp_path) -> tuple[Path, Page]:
    urls, figures = site_dbs
    code, out, err = cli("site", *(x for url in urls for x in ("--db", url)), "--out", str(tmp_path / "site"),
                         "--figures", str(figures))
    assert code == 0, err
    index = tmp_path / "site" / "index.html"
    assert str(index) in out
    page = Page()
    page.feed(index.read_text(encoding="utf-8"))
    return index, page


def test_site_is_self_contained_and_links_every_cell_to_its_runs(cli, site_dbs, tmp_path):
    index, page = _site(cli, site_dbs, tmp_path)
    # no external references: every src and href is a data: URI or a fragment of this page
    for tag, attributes in page.elements:
        for name in ("src", "href"):
            if name in attributes:
                value = attributes[name]
                assert not value.startswith(("http", "//")) and value.startswith(("data:", "#")), (tag, value)
        assert tag != "link", attributes
    images = [a for tag, a in page.elements if tag == "img"]
    assert len(images) == 1 and images[0]["src"].startswith("data:image/png;base64,")
    # the planar tables: 2 Std rows × (1 + 2 NSRs × (ours, thesis) + PPO) cells
    for table in ("success", "performance", "action-norm"):
        cells = page.tables[f"planar-planar-reach-{table}"]
        assert len(cells) == 2 * 6
        verdicts = [c for c in cells if "verdict" in c.get("class", "")]
        assert len(verdicts) == 2 * 2
        for cell in verdicts:
            assert cell["class"].split()[1] in ("verdict-agree", "verdict-differ", "verdict-undecided",
                                                "verdict-not-judged")
            assert cell.get("title"), cell
        # the 3-seed cell (Std 0.3, NSR 0) is not judged; Std 0.3 has no NSR 50 runs: a cell without a link
        assert any(c["class"] == "verdict verdict-not-judged" for c in verdicts)
        linked = [c["href"] for c in cells if c.get("href")]
        assert len(linked) == 3 * 2 + 1  # ours and thesis of the 3 TAAS cells with runs, PPO at Std 1 (0.3: none)
        for href in linked:
            assert href[1:] in page.ids, href
    # the shelf: one row per method, no thesis table: no verdict cells, each cell links to its runs
    shelf = page.tables["tiago-shelf-tiago-shelf-performance"]
    assert len(shelf) == 3 * 3 and not any("verdict" in c.get("class", "") for c in shelf)
    assert all(c["href"][1:] in page.ids for c in shelf if c.get("href")) and sum("href" in c for c in shelf) == 3
    # the claims tables: every verdict cell has a class and its detail as title
    claims = [c for table, cells in page.tables.items() if table.endswith("-claims") for c in cells]
    assert claims and all(c.get("title") for c in claims if "verdict" in c.get("class", ""))
    assert sum("verdict" in c.get("class", "") for c in claims) == len(page.tables["planar-planar-reach-claims"]) // 5 \
        + len(page.tables["tiago-shelf-tiago-shelf-claims"]) // 5
    # the runs lists: one <details> per cell, each with its job ids and seeds
    details = [a["id"] for tag, a in page.elements if tag == "details"]
    assert len(details) == 4 + 3
    text = index.read_text(encoding="utf-8")
    assert "TAAS, Std 1, NSR 50 %: 6 runs" in text


def test_site_renders_in_headless_chromium(cli, site_dbs, tmp_path):
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("chromium not installed: the rendering check needs `chromium --headless` on PATH")
    index, _ = _site(cli, site_dbs, tmp_path)
    shot = tmp_path / "shot.png"
    subprocess.run([browser, "--headless", "--disable-gpu", "--no-sandbox", f"--screenshot={shot}",
                    "--window-size=1200,2000", index.as_uri()], capture_output=True, timeout=120, check=False)
    assert shot.is_file() and shot.stat().st_size > 1000
    pixels = plt.imread(shot)
    assert pixels.shape[:2] == (2000, 1200)
    assert pixels[..., :3].std() > 0.01  # not blank: text and coloured cells


def test_site_needs_a_database(cli, tmp_path):
    code, _, _err = cli("site", "--db", str(tmp_path / "missing.sqlite"), "--out", str(tmp_path / "s"))
    assert code != 0 and not (tmp_path / "s" / "index.html").exists()


def test_report_format_html_is_a_fragment(cli, site_dbs):
    code, out, _ = cli("report", "--table", "success", "--env", "planar-reach", "--compare", "thesis",
                       "--format", "html", "--db", site_dbs[0][0])
    assert code == 0 and out.startswith('<table class="report">') and 'class="verdict verdict-' in out
