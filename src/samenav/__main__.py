"""``python -m samenav`` — list the commands of samenav, one line each.

The list is read from the installed package itself: every module that runs as a script (it has a top-level
``if __name__ == "__main__":``) is a command, and its summary is the first sentence of its docstring. A new command
therefore shows up here without being registered, and a removed one cannot linger. The sources are parsed, not
imported, so the listing does not pay for torch.
"""

from __future__ import annotations

import ast
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import samenav

PACKAGE_DIR = Path(samenav.__file__).resolve().parent


@dataclass(frozen=True)
class Command:
    """One ``python -m <module>`` entry point and the first sentence of its docstring."""

    module: str
    summary: str


def _runs_as_script(tree: ast.Module) -> bool:
    """Whether a module has a top-level ``if __name__ == "__main__":`` block."""
    for node in tree.body:
        if not isinstance(node, ast.If) or not isinstance(node.test, ast.Compare):
            continue
        test = node.test
        names = [test.left, *test.comparators]
        if any(isinstance(n, ast.Name) and n.id == "__name__" for n in names) and any(
            isinstance(n, ast.Constant) and n.value == "__main__" for n in names
        ):
            return True
    return False


def summary(docstring: str | None) -> str:
    """First sentence of a docstring that says more than the ``python -m ...`` usage line."""
    for paragraph in (docstring or "").strip().split("\n\n"):
        text = " ".join(paragraph.split())
        text = re.sub(r"\s*[:—-]?\s*``python -m [^`]*``\s*[:—-]?\s*", " ", text).strip()
        text = re.sub(r"\s+([.,;:])", r"\1", text.replace("``", "")).strip(" .:")
        if len(text.split()) < 3:
            continue
        match = re.match(r"(.+?[.!?])(\s|$)", text + ".")
        text = match.group(1) if match else text
        return text[:1].upper() + text[1:]
    return ""


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE_DIR.parent).with_suffix("").parts)
    if parts[-1] == "__main__":
        parts.pop()
    return ".".join(parts)


def commands(package_dir: Path = PACKAGE_DIR) -> list[Command]:
    """Every script module under ``package_dir``, sorted by module name (this listing itself excluded)."""
    found = []
    for path in sorted(package_dir.rglob("*.py")):
        if path == package_dir / "__main__.py":
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        if not _runs_as_script(tree):
            continue
        doc = ast.get_docstring(tree)
        if path.name == "__main__.py" and not doc:
            init = path.with_name("__init__.py")
            doc = ast.get_docstring(ast.parse(init.read_text(encoding="utf-8"))) if init.is_file() else None
        found.append(Command(_module_name(path), summary(doc)))
    return sorted(found, key=lambda c: c.module)


def render(cmds: Sequence[Command]) -> str:
    usage = [f"python -m {c.module}" for c in cmds]
    width = max(map(len, usage), default=0)
    lines = ["usage: python -m samenav.<command> [--help | arguments]", "", "commands:"]
    lines += [f"  {u:<{width}}  {c.summary}" for u, c in zip(usage, cmds, strict=True)]
    lines += ["", "Each command answers --help."]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if args and args[0] not in ("-h", "--help"):
        print(f"error: python -m samenav takes no arguments (got {args[0]!r}); run a command: "
              "python -m samenav.<command> (python -m samenav lists them)", file=sys.stderr)  # fmt: skip
        return 2
    print(render(commands()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
