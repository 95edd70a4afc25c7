"""Median time to generate each scene and to load it from the cache (``taric.sim.scenes``).

    python benchmarks/bench_scenes.py [--repeats 3] [--size-m 1600] [--cell-m 0.5]

Generation is ``make_scene``; loading is the second ``load_scene`` call on a temporary cache
directory (the first one generates and writes the .npz).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import tempfile
import time

import numpy as np
import scipy

from taric.sim.scenes import SCENES, load_scene, make_scene, scene_cache_path


def median_s(function, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--size-m", type=float, default=1600.0)
    parser.add_argument("--cell-m", type=float, default=0.5)
    args = parser.parse_args()
    versions = f"numpy {np.__version__}, scipy {scipy.__version__}"
    print(f"python {platform.python_version()}, {versions}, {platform.machine()}")
    n = round(args.size_m / args.cell_m)
    print(f"{args.size_m:g} m x {args.size_m:g} m, {args.cell_m:g} m cells ({n} x {n})")
    size = {"size_m": args.size_m, "cell_m": args.cell_m}
    with tempfile.TemporaryDirectory() as cache_dir:
        for name in SCENES:
            generate = median_s(lambda name=name: make_scene(name, 0, **size), args.repeats)
            load_scene(name, 0, cache_dir=cache_dir, **size)
            load = median_s(lambda name=name: load_scene(name, 0, cache_dir=cache_dir, **size), args.repeats)
            megabytes = scene_cache_path(name, 0, cache_dir=cache_dir, **size).stat().st_size / 1e6
            print(
                f"{name:>9}: generate median {generate:6.2f} s, load from cache median {load:6.3f} s"
                f" ({megabytes:.0f} MB)"
            )


if __name__ == "__main__":
    main()
