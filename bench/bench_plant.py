"""Cost of the beam model: build, rebuild at a new temperature, ZOH discretization, one plant step.

Run by ``run.py`` (``--only plant``), or alone: ``python bench/bench_plant.py [--quick]`` prints
the table. Options: ``plant.elements=5,20,50`` (meshes), ``plant.core=adf,ghm`` (core models).

Measured for each mesh and core model (treatment ``acld``, stack ``paper``):

* build: ``beam_model`` with an empty structure cache (assembly, calibration, fit, realization);
* rebuild: ``beam_model`` at another temperature with the structure cached (what the beam node
  pays on a runtime temperature change, before discretizing);
* discretize: exact zero-order hold at the default internal rate of 1 kHz
  (``scipy.linalg.expm`` of the augmented [[A, B], [0, 0]] dt);
* step: one ``x = Ad x + Bd u`` (numpy matrix-vector products), median over repeated blocks.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

TITLE = "Beam model: build, temperature rebuild, ZOH discretization and plant step cost"
ORDER = 15
INTERNAL_DT_S = 1e-3


def _options(options: list[str]) -> dict[str, str]:
    parsed = {}
    for item in options or []:
        key, _, value = item.partition("=")
        if key.startswith("plant."):
            parsed[key.removeprefix("plant.")] = value
    return parsed


def measure(elements: list[int], cores: list[str], quick: bool = False) -> list[dict[str, Any]]:
    """Time the model for each mesh and core model; returns one row per case."""
    import scipy.linalg

    from acld_plant import beam

    rows = []
    for core in cores:
        for n in elements:
            if core == "ghm" and n > 20:
                continue  # (2 + 2K) n states: 3600 at 50 elements, a minute per expm
            beam._structure_cached.cache_clear()
            t0, c0 = time.perf_counter(), time.process_time()
            model = beam.beam_model("acld", 20.0, "paper", n, core_model=core)
            build_s, build_cpu_s = time.perf_counter() - t0, time.process_time() - c0
            t0, c0 = time.perf_counter(), time.process_time()
            model = beam.beam_model("acld", 50.0, "paper", n, core_model=core)
            rebuild_s, rebuild_cpu_s = time.perf_counter() - t0, time.process_time() - c0
            size = model.n_states
            augmented = np.zeros((size + 2, size + 2))
            augmented[:size, :size] = model.A
            augmented[:size, size:] = model.B
            t0, c0 = time.perf_counter(), time.process_time()
            phi = scipy.linalg.expm(augmented * INTERNAL_DT_S)
            discretize_s, discretize_cpu_s = time.perf_counter() - t0, time.process_time() - c0
            ad, bd = phi[:size, :size].copy(), phi[:size, size:].copy()
            x = np.zeros(size)
            u = np.array([1e-3, 1.0])
            block = 200 if quick else 2000
            samples, cpu_samples = [], []
            for _ in range(5 if quick else 15):
                t0, c0 = time.perf_counter(), time.process_time()
                for _ in range(block):
                    x = ad @ x + bd @ u
                samples.append((time.perf_counter() - t0) / block)
                cpu_samples.append((time.process_time() - c0) / block)
            step_s, step_cpu_s = float(np.median(samples)), float(np.median(cpu_samples))
            if not np.all(np.isfinite(x)):
                raise RuntimeError(f"discrete plant diverged at {n} elements ({core})")
            rows.append(
                {
                    "core": core,
                    "elements": n,
                    "states": size,
                    "build_s": build_s,
                    "build_cpu_s": build_cpu_s,
                    "rebuild_s": rebuild_s,
                    "rebuild_cpu_s": rebuild_cpu_s,
                    "discretize_s": discretize_s,
                    "discretize_cpu_s": discretize_cpu_s,
                    "step_s": step_s,
                    "step_cpu_s": step_cpu_s,
                    "real_time_factor_1khz": INTERNAL_DT_S / step_s,
                }
            )
    return rows


def _table(rows: list[dict[str, Any]]) -> list[dict[str, str]]:
    return [
        {
            "core": r["core"],
            "elements": str(r["elements"]),
            "states": str(r["states"]),
            "build, wall / CPU (ms)": f"{r['build_s'] * 1e3:.1f} / {r['build_cpu_s'] * 1e3:.1f}",
            "rebuild at new T (ms)": f"{r['rebuild_s'] * 1e3:.1f} / {r['rebuild_cpu_s'] * 1e3:.1f}",
            "ZOH 1 kHz (ms)": f"{r['discretize_s'] * 1e3:.0f} / {r['discretize_cpu_s'] * 1e3:.0f}",
            "one step (us)": f"{r['step_s'] * 1e6:.1f} / {r['step_cpu_s'] * 1e6:.1f}",
            "x real time at 1 kHz": f"{r['real_time_factor_1khz']:.1f}",
        }
        for r in rows
    ]


def run(ctx) -> dict[str, Any]:
    """Benchmark entry point for ``run.py``."""
    from harness import add_source_paths

    add_source_paths()
    from acld_core.parameters import comma_list

    options = _options(ctx.options)
    elements = [int(v) for v in comma_list(options.get("elements", "5,20" if ctx.quick else "5,20,50"))]
    cores = list(comma_list(options.get("core", "adf,ghm")))
    rows = measure(elements, cores, ctx.quick)
    return {
        "rows": _table(rows),
        "notes": [
            "Treatment acld, stack paper; build with an empty structure cache, rebuild at 50 C with it "
            "cached; ZOH by expm of the augmented matrix at dt = 1 ms; step = x = Ad x + Bd u, median "
            "of repeated blocks. Each cell is wall / process CPU time: on a loaded machine the CPU "
            "time is the comparable figure. 'x real time' is 1 ms over the wall time of one step.",
            "Set OPENBLAS_NUM_THREADS=1 before starting: on 2 shared cores a multithreaded BLAS "
            "spends several times the CPU of one thread on these matrix-vector products.",
        ],
        "data": rows,
    }


def main(argv: list[str] | None = None) -> int:
    """Run alone: print the table."""
    argv = sys.argv[1:] if argv is None else argv
    quick = "--quick" in argv
    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root / "ros_ws" / "src" / "acld_plant"))
    rows = _table(measure([5, 20] if quick else [5, 20, 50], ["adf", "ghm"], quick))
    header = list(rows[0])
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        print("| " + " | ".join(row[key] for key in header) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
