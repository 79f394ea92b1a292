"""Benchmark of ``jcl-gen build``: cost over the decode floor, worker speed-up, peak memory.

Run from the repository root::

    python benchmarks/build.py                 # default recipe on the synthetic demo sample
    python benchmarks/build.py --skip-rss      # timings only
    python benchmarks/build.py --repeats 3     # best of 3 interleaved rounds (noisy machines)
    python benchmarks/build.py --scenarios     # no scenario recipes, the default recipe alone

It measures, in one run on the same machine:

* the floor: decoding every selected source scene once with ``load_scene`` (1 process);
* the full default build with 1 worker and with 2 workers (HDF5 + manifest);
* in the same rounds, the floor and the one-worker build of each scenario recipe
  (``--scenarios``, default class-incremental and nic: docs/scenarios.md), and for every
  recipe its cost per stored image: build / floor, milliseconds per stored image, and the
  build's time above its floor per stored image (what rendering, hashing, compressing and
  writing an image costs once its scene is decoded);
* the same floor and the one-worker build each alone in a fresh subprocess, alternately
  (``--fresh`` pairs), as a user runs them: ``jcl-gen build`` is a new process, and so is a
  program that only decodes every scene once;
* the peak RSS of a whole build process (``workers=1``) for 150 and 750 selected scenes, each in a
  fresh subprocess (``select.per_category`` 30 vs 150), to show memory does not grow with the scenes.

and prints the ratios (build / floor, targeted <= 2.0 with 1 worker), the CPU time of each build
(this process and its workers: a one-worker build runs its decode and compression in a helper
thread) and the speed-up.

In this process the floor of the first round is a fresh process's (its decode faults in about
2,000 pages per scene); the later rounds decode into the heap the builds have grown (a handful
of faults per scene), which is faster than a fresh process decodes with the allocator's default
settings: "best of" compares the builds with that warm floor. The fresh pairs compare like with
like.
"""

import argparse
import json
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from jacquard_cl_gen.builder import build  # noqa: E402
from jacquard_cl_gen.builder.inputs import ensure_sample, find_candidates, select_and_split  # noqa: E402
from jacquard_cl_gen.progress import set_quiet  # noqa: E402
from jacquard_cl_gen.recipe import load_recipe  # noqa: E402
from jacquard_cl_gen.source import load_scene  # noqa: E402

RSS_CHILD = """
import json, resource, sys
from jacquard_cl_gen.builder import build
from jacquard_cl_gen.progress import set_quiet
set_quiet(True)
r = build(sys.argv[1], sys.argv[2], jacquard_root=sys.argv[3], metadata=sys.argv[4], workers=1)
print(json.dumps({"scenes": r.n_scenes, "seconds": r.seconds,
                  "maxrss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


FRESH_CHILD = """
import json, sys
sys.path.insert(0, sys.argv[1])
from benchmarks.build import fresh_child
print(json.dumps(fresh_child(*sys.argv[2:])))
"""


def fresh_child(what, recipe_path, out, root, metadata) -> dict:
    """In a fresh process: the floor (``what == "floor"``) or a one-worker build, timed."""
    set_quiet(True)
    sources = ensure_sample()
    if what == "floor":
        seconds, n, faults = decode_floor(load_recipe(recipe_path), sources)
        return {"seconds": seconds, "scenes": n, "faults": faults}
    result = build(recipe_path, out, jacquard_root=root, metadata=metadata, workers=1, force=True)
    return {"seconds": result.seconds, "scenes": result.n_scenes}


def fresh_pairs(recipe_path, out, sources, pairs: int) -> list:
    """``pairs`` (floor, build) timings, each in its own fresh subprocess, alternating."""
    results = []
    for _ in range(pairs):
        pair = []
        for what in ("floor", "build"):
            proc = subprocess.run(
                [
                    sys.executable,
                    "-c",
                    FRESH_CHILD,
                    str(ROOT),
                    what,
                    str(recipe_path),
                    str(out),
                    str(sources.root),
                    str(sources.metadata),
                ],
                capture_output=True,
                text=True,
                cwd=ROOT,
            )
            if proc.returncode != 0:
                raise SystemExit(proc.stderr)
            pair.append(json.loads(proc.stdout.strip().splitlines()[-1]))
        results.append(tuple(pair))
    return results


def cpu_seconds() -> float:
    """User + system CPU time of this process and of its reaped children."""
    return sum(
        r.ru_utime + r.ru_stime
        for r in (
            resource.getrusage(resource.RUSAGE_SELF),
            resource.getrusage(resource.RUSAGE_CHILDREN),
        )
    )


def decode_floor(recipe, sources) -> tuple:
    """Seconds to decode every scene the build renders, once, in this process, the scene count
    and the page faults per scene.

    In a fresh process each scene's 8 MB of decoded arrays come from memory the allocator has
    just given back to the system (about 2,000 page faults per scene); once a build has run in
    the process its heap stays grown and the same decode takes fewer faults and less time. The
    rounds after the first therefore show the lower, warm floor (the build itself runs warm).
    """
    candidates = find_candidates(recipe, sources)
    plan = select_and_split(recipe, candidates)
    scenes = [candidates.scenes[sid] for rows in plan.values() for sid, _ in rows]
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    start = time.perf_counter()
    for scene in scenes:
        load_scene(scene, depth=recipe.source.depth)
    seconds = time.perf_counter() - start
    return (
        seconds,
        len(scenes),
        (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults) / len(scenes),
    )


def stored_images(h5_path) -> int:
    """Images (rgb samples) the build stores, every task and split together."""
    import h5py

    from jacquard_cl_gen import buildfile

    with h5py.File(h5_path, "r") as handle:
        return sum(
            handle[f"{buildfile.split_group(task, split)}/{buildfile.RGB}"].shape[0]
            for task in json.loads(handle[buildfile.TASKS].attrs[buildfile.TASK_IDS_ATTR])
            for split in buildfile.SPLITS
        )


def measure_scenarios(paths, sources, tmp, rounds) -> None:
    """Append to ``rounds[name]`` one :class:`Measured` per recipe: its floor (every scene it
    renders decoded once) and its one-worker build, in this process."""
    for path in paths:
        cpu = cpu_seconds()
        floor, n, _ = decode_floor(load_recipe(path), sources)
        floor_cpu, cpu = cpu_seconds() - cpu, cpu_seconds()
        result = build(
            path,
            tmp / path.stem,
            jacquard_root=sources.root,
            metadata=sources.metadata,
            workers=1,
            force=True,
        )
        measured = Measured(
            floor, floor_cpu, result.seconds, cpu_seconds() - cpu, n, stored_images(result.h5_path)
        )
        rounds.setdefault(path.stem, []).append(measured)
        print(
            f"          {path.stem}: floor {floor:7.1f} s ({n} scenes), build workers=1 "
            f"{result.seconds:7.1f} s = {result.seconds / floor:.2f}x  CPU {measured.build_cpu:.1f} "
            f"s = {measured.build_cpu / floor_cpu:.2f}x the floor's  ({measured.images} images "
            f"stored, {result.bytes / 2**20:.0f} MiB)"
        )


@dataclass(frozen=True)
class Measured:
    """One round of one recipe: floor and one-worker build, wall and CPU seconds."""

    floor: float
    floor_cpu: float
    build: float
    build_cpu: float
    scenes: int  # decoded once by the floor, rendered by the build
    images: int  # stored by the build, every task and split

    def line(self, name) -> str:
        """The recipe's cost per stored image (wall time; CPU time beside it)."""
        above, cpu_above = self.build - self.floor, self.build_cpu - self.floor_cpu
        return (
            f"per stored image  {name:<18} build / floor {self.build / self.floor:.2f}x "
            f"(CPU {self.build_cpu / self.floor_cpu:.2f}x); {1000 * self.build / self.images:.2f} "
            f"ms per image ({self.images} images of {self.scenes} decoded scenes); above the "
            f"floor {1000 * above / self.images:.2f} ms per image (CPU "
            f"{1000 * cpu_above / self.images:.2f} ms) = {above / self.images / (self.floor / self.scenes):.3f}"
            f" of one scene's decode"
        )


def scaled_recipe(recipe_path: Path, per_category: int, folder: Path) -> Path:
    """The recipe with ``select.per_category`` set and the splits scaled to match."""
    text = recipe_path.read_text()
    recipe = load_recipe(recipe_path)
    factor = per_category / recipe.select.per_category
    sp = recipe.splits
    train, val = int(sp.train * factor), int(sp.val * factor)
    test = int(sp.test * factor)
    text = re.sub(
        r"select: \{[^}]*\}",
        f"select: {{per_category: {per_category}, seed: {recipe.select.seed}}}",
        text,
        count=1,
    )
    text = re.sub(
        r"splits: \{[^}]*\}",
        f"splits: {{train: {train}, val: {val}, test: {test}, "
        f"group_by: {sp.group_by}, seed: {sp.seed}}}",
        text,
        count=1,
    )
    path = folder / f"{recipe_path.stem}-{per_category}.yaml"
    path.write_text(text)
    return path


def peak_rss(recipe_path, out, sources) -> dict:
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            RSS_CHILD,
            str(recipe_path),
            str(out),
            str(sources.root),
            str(sources.metadata),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    if proc.returncode != 0:
        raise SystemExit(proc.stderr)
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    result["children_maxrss_mib"] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return result


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--recipe", type=Path, default=ROOT / "recipes" / "default.yaml")
    parser.add_argument("--skip-rss", action="store_true")
    parser.add_argument(
        "--fresh",
        type=int,
        default=3,
        help="pairs of (floor, one-worker build), each alone in a fresh process (0: none)",
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="rounds of floor, 1 worker, 2 workers, interleaved; the best of each is compared",
    )
    parser.add_argument(
        "--scenarios",
        nargs="*",
        default=["class-incremental", "nic"],
        metavar="NAME",
        help="scenario recipes (recipes/NAME.yaml) measured in the same rounds, one worker "
        "(default: class-incremental nic; none: the default recipe alone)",
    )
    args = parser.parse_args()
    set_quiet(True)
    sources = ensure_sample()
    recipe = load_recipe(args.recipe)
    scenario_paths = [ROOT / "recipes" / f"{name}.yaml" for name in args.scenarios]
    with tempfile.TemporaryDirectory(prefix="jcl-bench-") as tmp:
        tmp = Path(tmp)
        floors, runs, cpus = [], {1: [], 2: []}, {1: [], 2: []}
        images, scenario_rounds, default_rounds = None, {}, []
        for round_ in range(args.repeats):  # interleaved, so that a change of load hits all three
            floor_cpu = cpu_seconds()
            floor, n, faults = decode_floor(recipe, sources)
            floor_cpu = cpu_seconds() - floor_cpu
            floors.append(floor)
            print(
                f"round {round_ + 1}: floor   decode {n} scenes once (load_scene): {floor:7.1f} s "
                f" ({1000 * floor / n:.1f} ms/scene, {faults:.0f} page faults/scene)"
            )
            for workers in (1, 2):
                cpu = cpu_seconds()
                result = build(
                    args.recipe,
                    tmp / f"w{workers}",
                    jacquard_root=sources.root,
                    metadata=sources.metadata,
                    workers=workers,
                    force=True,
                )
                cpus[workers].append(cpu_seconds() - cpu)
                runs[workers].append(result.seconds)
                print(
                    f"round {round_ + 1}: build   workers={workers}: {result.seconds:7.1f} s  ratio to this "
                    f"round's floor {result.seconds / floor:.2f}x  CPU {cpus[workers][-1]:.1f} s"
                    f"  ({result.bytes / 2**20:.0f} MiB, {result.n_scenes} scenes x {result.n_tasks} tasks)"
                )
            images = images or stored_images(result.h5_path)
            default_rounds.append(Measured(floor, floor_cpu, runs[1][-1], cpus[1][-1], n, images))
            measure_scenarios(scenario_paths, sources, tmp / "scenarios", scenario_rounds)
        floor = min(floors)
        print(f"best of {args.repeats}: floor {floor:.1f} s", end="")
        for workers in (1, 2):
            best = min(runs[workers])
            print(
                f"; workers={workers} {best:.1f} s = {best / floor:.2f}x (CPU {min(cpus[workers]) / floor:.2f}x)",
                end="",
            )
        print()
        same = (tmp / "w1" / f"{recipe.name}.h5").read_bytes() == (
            tmp / "w2" / f"{recipe.name}.h5"
        ).read_bytes()
        print(
            f"speed-up 2 workers vs 1: {min(runs[1]) / min(runs[2]):.2f}x   byte-identical outputs: {same}"
        )
        for name, measured in [(recipe.name, default_rounds), *scenario_rounds.items()]:
            print(min(measured, key=lambda m: m.build / m.floor).line(name))  # its best round
        if args.fresh:
            ratios = []
            for number, (floor_run, build_run) in enumerate(
                fresh_pairs(args.recipe, tmp / "fresh", sources, args.fresh), start=1
            ):
                ratios.append(build_run["seconds"] / floor_run["seconds"])
                print(
                    f"fresh pair {number}: floor {floor_run['seconds']:.1f} s ({floor_run['faults']:.0f} page "
                    f"faults/scene), build workers=1 {build_run['seconds']:.1f} s: {ratios[-1]:.2f}x"
                )
            print(
                f"fresh processes, {args.fresh} pairs: build / floor {min(ratios):.2f}x to {max(ratios):.2f}x, "
                f"median {statistics.median(ratios):.2f}x"
            )
        if args.skip_rss:
            return
        for per_category in (30, recipe.select.per_category):
            path = scaled_recipe(args.recipe, per_category, tmp)
            rss = peak_rss(path, tmp / f"rss{per_category}", sources)
            print(
                f"peak RSS  {per_category * len(recipe.categories or ()) or per_category} selected / "
                f"{rss['scenes']} rendered scenes (workers=1): {rss['maxrss_mib']:.0f} MiB "
                f"({rss['seconds']:.1f} s)"
            )


if __name__ == "__main__":
    main()
