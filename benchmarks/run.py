"""Run every benchmark (``benchmarks/bench_*.py``); each writes its JSON under ``benchmarks/results/``.

``make bench`` calls this; ``python benchmarks/run.py env model`` runs a subset by name.
"""

from __future__ import annotations

import importlib.util
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(names: list[str]) -> int:
    failed = []
    for path in sorted(HERE.glob("bench_*.py")):
        name = path.stem.removeprefix("bench_")
        if names and name not in names:
            continue
        spec = importlib.util.spec_from_file_location(path.stem, path)
        module = importlib.util.module_from_spec(spec)
        assert spec.loader is not None
        spec.loader.exec_module(module)
        print(f"== {name} ==", flush=True)
        start = time.perf_counter()
        try:
            module.main()
        except Exception as err:  # keep the other benchmarks' results
            failed.append(name)
            print(f"benchmark {name} failed: {err!r}", file=sys.stderr)
        print(f"({name}: {time.perf_counter() - start:.1f} s)\n", flush=True)
    if failed:
        print(f"failed benchmarks: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
