"""Print a quick-start command of README.md: ``run`` (the first line) or ``test`` (the second)."""

import sys
from pathlib import Path


def quickstart_lines(readme: Path) -> list[str]:
    text = readme.read_text()
    section = text.split("## Quick start", 1)[1]
    block = section.split("```bash\n", 1)[1].split("```", 1)[0]
    return [line for line in block.splitlines() if line.strip()]


if __name__ == "__main__":
    lines = quickstart_lines(Path(__file__).resolve().parent.parent / "README.md")
    print(lines[{"run": 0, "test": 1}[sys.argv[1]]])
