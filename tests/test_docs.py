"""The README's config table is generated from params.py; it must not go stale."""
from pathlib import Path

from taichi_sph.params import markdown_table

README = Path(__file__).resolve().parent.parent / "README.md"


def test_readme_config_table_is_current():
    text = README.read_text()
    begin, end = "<!-- params:begin -->\n", "<!-- params:end -->"
    assert begin in text and end in text
    table = text.split(begin, 1)[1].split(end, 1)[0].strip()
    assert table == markdown_table().strip(), "README is stale: paste the output of `python -m taichi_sph.params` between the params markers"
