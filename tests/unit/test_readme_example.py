"""The library example (docs/library.md, linked from the README) runs as written and says what
the page says it does."""

import contextlib
import io
import re
from pathlib import Path

README = Path(__file__).parents[2] / "docs" / "library.md"


def test_the_readme_example_runs_and_flags_the_coasting_frictions() -> None:
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)
    assert len(blocks) == 1
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(blocks[0], str(README), "exec"), {})
    flags = {line.split()[0]: line.split("±")[1].split(maxsplit=1)[1] for line in
             printed.getvalue().splitlines()}  # fmt: skip
    assert flags["omega_lr_radps"] == "valid"
    assert flags["reference_speed_mps"] == "valid"
    assert flags["mu_lr"] == "not valid"
