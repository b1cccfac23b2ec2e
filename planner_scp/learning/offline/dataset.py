"""Dataset generation: sample problems, solve them cold with GuSTO, store inputs, solutions, statistics.

Why this shape: 13,000 solves take an hour or more, so the work is split into *shards* (a run
of consecutive sample indices of one environment and category) that are solved in parallel, on
all local cores (joblib/loky) or on an existing Dask distributed cluster (``scheduler=``
``tcp://host:port``). Workers only compute; the driver process writes each finished shard
atomically (temporary file, then ``os.replace``), so killing the run loses at most the shards in
flight, and a rerun skips every shard already on disk (no duplicates: a shard's name is its
content's key).

Directory layout::

    manifest.json                      format, package version, sampler and solver settings, plan
    <env>-<category>-<start>-<stop>.npz  one shard, sample indices start..stop-1 (6 digits each)

Shard arrays (``np.load(path)`` without pickle; n = problems in the shard, N = ``num_knots``):

=================  ===============  ===================================================================
``index``          (n,) int64       sample index: ``sampler.sample_problem(env, category, seed, index)``
``status``         (n,) str         ``PlanStatus`` value (``solved``, ``failed``, ...) or ``error``
``cost``           (n,) float64     control cost of the returned trajectory
``scp_iterations`` (n,) int64       GuSTO iterations
``qp_iterations``  (n,) int64       OSQP ADMM iterations summed over all SCP iterations
``solve_time_s``   (n,) float64     wall time of ``plan`` (``qp_time_s``: the part inside OSQP)
``horizon_s``      (n,) float64     the problem's horizon T
``start``          (n, 13) float64  start state (r, v, q, w)
``goal``           (n, 7) float64   goal pose (r, q)
``obstacle``       (n, 6) float64   obstacle ``min`` (3) and ``max`` (3); NaN when there is none
``obstacles``      (n, K, 6) f8     every obstacle's ``min``/``max``, NaN-padded to the shard's most
                                    (K >= 1); :func:`load` builds it from ``obstacle`` for older shards
``features``       (n, 20) float64  network input (:mod:`planner_scp.learning.runtime.features`)
``start_sign``     (n,) float64     sign applied to the start quaternion in ``features``
``x``              (n, N+1, 13) f4  state trajectory of the result (float32 to keep shards small)
``u``              (n, N, 6) f4     controls u_0..u_{N-1}
=================  ===============  ===================================================================

Failed solves are kept (they say where the solver struggles) and dropped by :func:`load` with
``solved_only=True``, which is what training uses.
"""

from __future__ import annotations

import hashlib
import json
import time
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from planner_scp.core.atomic import atomic_open
from planner_scp.learning.offline.parallel import map_unordered

FORMAT = "planner_scp.dataset/1"
MANIFEST = "manifest.json"
SLUGS = {"TransOnly": "trans", "Trans+RotOnly": "transrot", "Obs_Seen": "obsseen", "Obs_OOD": "obsood",
         "Obs_Multi": "obsmulti", "Obs_Line": "obsline", "Obs_2": "obs2", "Obs_3": "obs3", "Long": "long"}
CATEGORY_OF_SLUG = {v: k for k, v in SLUGS.items()}
#: the paper's training set: about 11,000 ISS and 2,000 granite problems (split across categories ours)
PAPER_PLAN = (("iss", "TransOnly", 2000), ("iss", "Trans+RotOnly", 4000), ("iss", "Obs_Seen", 5000),
              ("granite", "TransOnly", 400), ("granite", "Trans+RotOnly", 800), ("granite", "Obs_Seen", 800))
#: settings that must match for a rerun to resume into the same directory
_RESUME_KEYS = ("format", "seed", "num_knots", "shard_size", "solver")


@dataclass(frozen=True)
class DatasetSpec:
    """What to generate: ``plan`` rows ``(environment, category, count)`` and how to solve them."""

    plan: tuple[tuple[str, str, int], ...] = PAPER_PLAN
    seed: int = 1
    num_knots: int = 40
    shard_size: int = 50
    solver: dict[str, Any] = field(default_factory=dict)  # GustoConfig overrides

    def shards(self) -> list[ShardTask]:
        """All shards of the plan, heavy categories first (better load balance at the end)."""
        tasks = []
        for env, category, count in self.plan:
            for start in range(0, int(count), self.shard_size):
                tasks.append(ShardTask(env, category, start, min(start + self.shard_size, int(count))))
        order = {"Obs_Multi": 0, "Obs_Seen": 0, "Obs_OOD": 0, "Trans+RotOnly": 1, "TransOnly": 2}
        return sorted(tasks, key=lambda t: (order.get(t.category, 3), t.environment != "granite", t.start))


@dataclass(frozen=True)
class ShardTask:
    environment: str
    category: str
    start: int
    stop: int

    @property
    def filename(self) -> str:
        return f"{self.environment}-{SLUGS[self.category]}-{self.start:06d}-{self.stop:06d}.npz"

    @property
    def size(self) -> int:
        return self.stop - self.start


@dataclass
class GenerateReport:
    """What one :func:`generate` call did."""

    directory: Path
    shards_total: int
    shards_skipped: int  # already on disk (resumed)
    shards_written: int
    problems_written: int
    solved_written: int
    elapsed_s: float


# ----------------------------------------------------------------------------- solving (workers)

def solve_shard(task: ShardTask, seed: int, num_knots: int, solver: dict[str, Any]) -> dict[str, np.ndarray]:
    """Sample and cold-solve the problems of one shard; returns the shard's arrays.

    Runs in a worker (loky process or Dask worker): everything it needs is in its arguments,
    and the problems are re-created from their seeds, so nothing large travels to the worker.
    """
    from planner_scp.learning.offline.sampler import sample_problem
    from planner_scp.learning.runtime.features import encode
    from planner_scp.scp.config import GustoConfig
    from planner_scp.scp.gusto import plan

    config = GustoConfig().with_overrides(solver, field_prefix="solver")
    n, K = task.size, num_knots
    out: dict[str, np.ndarray] = {
        "index": np.arange(task.start, task.stop, dtype=np.int64),
        "status": np.empty(n, dtype="<U16"),
        "cost": np.full(n, np.nan), "scp_iterations": np.zeros(n, np.int64), "qp_iterations": np.zeros(n, np.int64),
        "solve_time_s": np.zeros(n), "qp_time_s": np.zeros(n), "horizon_s": np.zeros(n),
        "start": np.zeros((n, 13)), "goal": np.zeros((n, 7)), "obstacle": np.full((n, 6), np.nan),
        "features": np.zeros((n, 20)), "start_sign": np.ones(n),
        "x": np.full((n, K + 1, 13), np.nan, np.float32), "u": np.full((n, K, 6), np.nan, np.float32),
    }
    boxes: list[list[np.ndarray]] = []
    for row, index in enumerate(range(task.start, task.stop)):
        problem = sample_problem(task.environment, task.category, seed, index, num_knots).problem
        boxes.append([np.concatenate([b.lo, b.hi]) for b in problem.obstacles])
        out["horizon_s"][row] = problem.horizon_s
        out["start"][row] = problem.start.as_vector()
        out["goal"][row] = np.concatenate([problem.goal.position, problem.goal.orientation])
        if problem.obstacles:
            out["obstacle"][row] = np.concatenate([problem.obstacles[0].lo, problem.obstacles[0].hi])
        out["features"][row], out["start_sign"][row] = encode(problem)
        try:
            result = plan(problem, config)
        except Exception as exc:  # noqa: BLE001  (plan() should never raise; if it does, it is data)
            out["status"][row] = "error"
            out["cost"][row] = np.nan
            del exc
            continue
        out["status"][row] = result.status.value
        out["cost"][row] = result.cost
        out["scp_iterations"][row] = result.scp_iterations
        out["qp_iterations"][row] = result.qp_iterations
        out["solve_time_s"][row] = result.solve_time_s
        out["qp_time_s"][row] = result.qp_time_s
        if result.trajectory is not None:
            out["x"][row] = result.trajectory.x
            out["u"][row] = result.trajectory.u
    out["obstacles"] = pad_obstacles(boxes)
    return out


def pad_obstacles(boxes: Sequence[Sequence[np.ndarray]], width: int = 1) -> np.ndarray:
    """Per-row lists of ``min``/``max`` 6-vectors -> (n, K, 6) NaN-padded, K = max(width, longest row)."""
    k = max([width, *(len(b) for b in boxes)])
    out = np.full((len(boxes), k, 6), np.nan)
    for row, b in enumerate(boxes):
        if b:
            out[row, :len(b)] = np.asarray(b, float)
    return out


# ----------------------------------------------------------------------------- files (driver)

def write_shard(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write a shard atomically: a crash or kill leaves either the whole file or none."""
    with atomic_open(path, "wb", durable=True) as fh:
        np.savez_compressed(fh, **arrays)


def read_shard(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def _shard_ok(path: Path, task: ShardTask) -> bool:
    try:
        with np.load(path, allow_pickle=False) as data:
            index = data["index"]
        return index.shape == (task.size,) and int(index[0]) == task.start
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return False


def _package_version() -> str:
    import planner_scp

    return planner_scp.__version__


def _git_commit() -> str | None:
    import subprocess

    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], check=False, cwd=Path(__file__).resolve().parent, capture_output=True,
                             text=True, timeout=5)
        return (out.stdout.strip() or None) if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def build_manifest(spec: DatasetSpec) -> dict[str, Any]:
    """The manifest of a dataset: everything needed to regenerate or interpret it."""
    from planner_scp.files.environment import load_environment
    from planner_scp.learning.runtime.features import FEATURE_NAMES, NO_OBSTACLE
    from planner_scp.scp.config import GustoConfig

    envs = sorted({env for env, _, _ in spec.plan})
    sampler = {}
    for name in envs:
        env = load_environment(name)
        sampler[name] = {"sampling": dict(env.sampling), "planar": env.planar, "keep_in": env.keep_in.to_dict(),
                         "robot": {"mass": env.robot.mass, "inertia": env.robot.inertia.tolist(),
                                   "radius": env.robot.radius},
                         "limits": env.default_limits.to_dict()}
    return {
        "format": FORMAT,
        "package_version": _package_version(),
        "git_commit": _git_commit(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "seed": spec.seed,
        "num_knots": spec.num_knots,
        "shard_size": spec.shard_size,
        "plan": [{"environment": e, "category": c, "count": int(n)} for e, c, n in spec.plan],
        "sampler": {"module": "planner_scp.learning.offline.sampler.sample_problem", "horizon": "default rule",
                    "environments": sampler},
        "solver": {"initial_guess": "cold", "config": GustoConfig().with_overrides(spec.solver).to_dict()},
        "features": {"names": list(FEATURE_NAMES), "no_obstacle": NO_OBSTACLE},
        "arrays": "see planner_scp.learning.offline.dataset module docstring",
    }


def _comparable(manifest: dict[str, Any]) -> dict[str, Any]:
    return {k: manifest.get(k) for k in _RESUME_KEYS}


def _write_json(path: Path, data: dict[str, Any]) -> None:
    with atomic_open(path, "w") as fh:
        json.dump(data, fh, indent=1, sort_keys=True)


def _prepare(directory: Path, spec: DatasetSpec) -> dict[str, Any]:
    """Create the directory and manifest, or check that an existing one matches ``spec``."""
    directory.mkdir(parents=True, exist_ok=True)
    for stale in directory.glob(".*.tmp"):  # temporary files of a killed run
        stale.unlink()
    manifest = build_manifest(spec)
    path = directory / MANIFEST
    if path.exists():
        old = json.loads(path.read_text())
        if _comparable(old) != _comparable(manifest):
            diff = [k for k in _RESUME_KEYS if old.get(k) != manifest.get(k)]
            raise ValueError(f"{directory} holds a dataset with other settings ({', '.join(diff)}); "
                             "use a new directory or the same settings to resume")
        # keep the original creation facts, extend the plan when counts grew
        old_plan = {(p["environment"], p["category"]): p["count"] for p in old.get("plan", [])}
        for p in manifest["plan"]:
            old_plan[(p["environment"], p["category"])] = max(p["count"], old_plan.get((p["environment"], p["category"]), 0))
        old["plan"] = [{"environment": e, "category": c, "count": n} for (e, c), n in old_plan.items()]
        manifest = old
    _write_json(path, manifest)
    return manifest


def generate(directory: str | Path, spec: DatasetSpec, jobs: int = -1, scheduler: str | None = None,
             progress: bool = True, on_shard: Callable[[ShardTask], None] | None = None) -> GenerateReport:
    """Generate (or resume) the dataset ``spec`` into ``directory``.

    ``jobs``: local worker processes (-1 = all cores); ``scheduler``: address of a running Dask
    scheduler (``tcp://host:port``), which replaces the local pool. ``on_shard`` is called after
    each shard is on disk (the tests use it to interrupt a run).
    """
    t0 = time.perf_counter()
    directory = Path(directory)
    manifest = _prepare(directory, spec)
    del manifest
    all_tasks = spec.shards()
    todo = [t for t in all_tasks if not _shard_ok(directory / t.filename, t)]
    report = GenerateReport(directory, len(all_tasks), len(all_tasks) - len(todo), 0, 0, 0, 0.0)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=sum(t.size for t in todo), unit="problem", desc=f"dataset {directory.name}",
                   dynamic_ncols=True, smoothing=0.05)
        if report.shards_skipped:
            bar.write(f"resuming: {report.shards_skipped} of {len(all_tasks)} shards already on disk")
    runner = map_unordered(solve_shard, todo, (spec.seed, spec.num_knots, spec.solver), jobs=jobs, scheduler=scheduler)
    try:
        for task, arrays in runner:
            write_shard(directory / task.filename, arrays)
            solved = int(np.sum(arrays["status"] == "solved"))
            report.shards_written += 1
            report.problems_written += task.size
            report.solved_written += solved
            if bar is not None:
                bar.update(task.size)
                bar.set_postfix(solved=f"{report.solved_written}/{report.problems_written}")
            if on_shard is not None:
                on_shard(task)
    finally:
        if bar is not None:
            bar.close()
        runner.close()
    report.elapsed_s = time.perf_counter() - t0
    return report


# ----------------------------------------------------------------------------- reading

@dataclass
class Dataset:
    """All rows of a dataset directory, concatenated; ``environment``/``category`` per row."""

    arrays: dict[str, np.ndarray]
    manifest: dict[str, Any]
    manifest_sha256: str

    def __len__(self) -> int:
        return int(self.arrays["index"].shape[0])

    def __getitem__(self, key: str) -> np.ndarray:
        return self.arrays[key]

    def subset(self, mask: np.ndarray) -> Dataset:
        return Dataset({k: v[mask] for k, v in self.arrays.items()}, self.manifest, self.manifest_sha256)


def manifest_sha256(directory: str | Path) -> str:
    """Hash of the manifest file (the model sidecar records it to name its training data)."""
    return hashlib.sha256((Path(directory) / MANIFEST).read_bytes()).hexdigest()


def _parse_name(name: str) -> tuple[str, str] | None:
    parts = name[:-4].split("-")
    if len(parts) != 4 or parts[1] not in CATEGORY_OF_SLUG:
        return None
    return parts[0], CATEGORY_OF_SLUG[parts[1]]


def load(directories: str | Path | Sequence[str | Path], solved_only: bool = True) -> Dataset:
    """Read one or more dataset directories (``solved_only`` drops failed solves, as training must)."""
    if isinstance(directories, (str, Path)):
        directories = [directories]
    chunks: list[dict[str, np.ndarray]] = []
    manifests = []
    hashes = []
    for directory in directories:
        directory = Path(directory)
        manifest = json.loads((directory / MANIFEST).read_text())
        manifests.append(manifest)
        hashes.append(manifest_sha256(directory))
        for path in sorted(directory.glob("*.npz")):
            parsed = _parse_name(path.name)
            if parsed is None:
                continue
            arrays = read_shard(path)
            n = arrays["index"].shape[0]
            arrays["environment"] = np.full(n, parsed[0], dtype="<U16")
            arrays["category"] = np.full(n, parsed[1], dtype="<U16")
            if "obstacles" not in arrays:  # shards written before the multi-obstacle category
                arrays["obstacles"] = arrays["obstacle"][:, None, :].astype(float)
            chunks.append(arrays)
    if not chunks:
        raise FileNotFoundError(f"no dataset shards in {', '.join(map(str, directories))}")
    knots = {c["u"].shape[1] for c in chunks}
    if len(knots) > 1:
        raise ValueError(f"datasets with different N {sorted(knots)} cannot be concatenated")
    width = max(c["obstacles"].shape[1] for c in chunks)
    for c in chunks:
        if c["obstacles"].shape[1] < width:
            pad = np.full((c["obstacles"].shape[0], width - c["obstacles"].shape[1], 6), np.nan)
            c["obstacles"] = np.concatenate([c["obstacles"], pad], axis=1)
    arrays = {k: np.concatenate([c[k] for c in chunks]) for k in chunks[0]}
    combined = manifests[0] if len(manifests) == 1 else {"parts": manifests}
    digest = hashes[0] if len(hashes) == 1 else hashlib.sha256("".join(hashes).encode()).hexdigest()
    data = Dataset(arrays, combined, digest)
    if solved_only:
        data = data.subset(data["status"] == "solved")
    return data


def summary(data: Dataset) -> dict[str, Any]:
    """Counts, solve rates and mean statistics per environment and category."""
    out: dict[str, Any] = {}
    for env in sorted(set(data["environment"])):
        for cat in sorted(set(data["category"])):
            m = (data["environment"] == env) & (data["category"] == cat)
            if not m.any():
                continue
            ok = data["status"][m] == "solved"
            out[f"{env}/{cat}"] = {"problems": int(m.sum()), "solved": int(ok.sum()),
                                   "mean_qp_iterations": float(data["qp_iterations"][m].mean()),
                                   "mean_scp_iterations": float(data["scp_iterations"][m].mean()),
                                   "mean_solve_time_s": float(data["solve_time_s"][m].mean())}
    return out


def spec_to_dict(spec: DatasetSpec) -> dict[str, Any]:
    return asdict(spec)
