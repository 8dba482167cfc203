"""Run every benchmark, write benchmarks/results/<name>.json and the README summary.

Usage: ``python benchmarks/run.py [name ...]`` (names: the ``bench_<name>.py`` files).
Each module exposes ``run() -> dict``; ``summary(result) -> list[(metric, value)]`` is
optional and gives the rows of the README table.
"""

from __future__ import annotations

import importlib.util
import json
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RESULTS = HERE / "results"
README = ROOT / "README.md"
BEGIN, END = "<!-- bench:begin -->", "<!-- bench:end -->"


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(HERE))
    sys.modules[spec.name] = mod  # so worker processes can unpickle its functions
    spec.loader.exec_module(mod)
    return mod


def _flatten(prefix, value, rows, depth=0):
    if isinstance(value, dict) and depth < 3:
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else k, v, rows, depth + 1)
    elif isinstance(value, int | float | str | bool) or value is None:
        rows.append((prefix, value))


def main(argv: list[str]) -> int:
    RESULTS.mkdir(parents=True, exist_ok=True)
    files = sorted(HERE.glob("bench_*.py"))
    if argv:
        files = [f for f in files if f.stem.removeprefix("bench_") in argv]
    machine = {"python": platform.python_version(), "machine": platform.machine(),
               "processor": platform.processor(), "cpus": __import__("os").cpu_count()}
    summaries = {}
    for f in files:
        name = f.stem.removeprefix("bench_")
        print(f"== {name}", flush=True)
        mod = _load(f)
        t0 = time.perf_counter()
        result = mod.run()
        result = {"benchmark": name, "machine": machine,
                  "wall_seconds": time.perf_counter() - t0,
                  "date": time.strftime("%Y-%m-%d"), "result": result}
        (RESULTS / f"{name}.json").write_text(json.dumps(result, indent=1) + "\n")
        rows = mod.summary(result["result"]) if hasattr(mod, "summary") else None
        summaries[name] = rows
        print(json.dumps(result["result"], indent=1)[:3000], flush=True)
    _update_readme()
    return 0


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _update_readme() -> None:
    """Rewrite the README's benchmark section from every results file present."""
    lines = [BEGIN, "", "| benchmark | figure | value |", "| --- | --- | --- |"]
    for path in sorted(RESULTS.glob("*.json")):
        data = json.loads(path.read_text())
        name = data["benchmark"]
        mod_path = HERE / f"bench_{name}.py"
        rows = None
        if mod_path.exists():
            mod = _load(mod_path)
            if hasattr(mod, "summary"):
                try:
                    rows = mod.summary(data["result"])
                except (KeyError, IndexError, TypeError):  # results older than the module
                    rows = None
        if rows is None:
            rows = []
            _flatten("", data["result"], rows)
            rows = rows[:12]
        for metric, value in rows:
            lines.append(f"| {name} | {metric} | {_fmt(value)} |")
    lines += ["", "Measured by `make bench` on this project's 2-core machine; raw JSON in "
              "`benchmarks/results/`.", "", END]
    text = README.read_text()
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        text = head + "\n".join(lines) + tail
    else:
        text += "\n" + "\n".join(lines) + "\n"
    README.write_text(text)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
