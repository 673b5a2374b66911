"""The README is the landing page: short, its quickstart runs, its links point at files that exist."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _local_links(text: str) -> list[str]:
    """Targets of Markdown links and images that are paths in the repository (no URL, no anchor)."""
    targets = re.findall(r"\]\(([^)\s]+)\)", text)
    return [t.split("#")[0] for t in targets if not re.match(r"^[a-z]+:", t) and not t.startswith("#")]


def _missing(text: str, root: Path) -> list[str]:
    return [t for t in _local_links(text) if not (root / t).exists()]


def test_readme_is_a_landing_page():
    assert len(README.splitlines()) <= 300
    assert "make test" in README and "make demo" in README  # the two set-up commands CI and users rely on


def test_readme_links_exist():
    links = _local_links(README)
    assert any(link.startswith("docs/guide/") for link in links)
    assert _missing(README, ROOT) == []


def test_a_broken_link_is_caught():
    # Negative control: a link to a page that does not exist is reported, a URL is not a path.
    text = "[a](docs/guide/no-such-page.md) [b](https://example.org/x.md) [c](#anchor) [d](LICENSE)"
    assert _missing(text, ROOT) == ["docs/guide/no-such-page.md"]


def test_quickstart_runs(tmp_path, monkeypatch):
    block = README.split("## Quickstart", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(block, "README.md quickstart", "exec"), namespace)
    model, img = namespace["model"], namespace["img"]
    assert model["logY"].U.shape == (6561, 64) and model["logY"].V.shape == (1024, 64)
    assert img.shape == (32, 32, 3)
    assert (tmp_path / "leather.npz").is_file()
