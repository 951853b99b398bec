"""The data-collection learner (`pih collect`): wrench/offset pairs from GAC probes.

With the hole at its known position, each probe introduces an offset d ~ U[-R, R]^2 (paper,
"Experiment Details"), runs one GAC probe through the env and records the quasi-steady wrench.

Determinism: the plan (every offset and every per-probe seed) is drawn up front from the master
seed, and each probe runs on a fresh `reset(seed=probe_seed)`, so the dataset is the same for any
number of workers and any interruption history.

Crash safety: probes are run in fixed chunks; each finished chunk is written atomically (temp
file + rename) into `<out>.parts/`, next to a `plan.json`. `resume=True` reruns only the missing
chunks; the final file is assembled atomically and the parts are removed.

File format (schema 1), an `.npz` readable with plain `np.load(path)` (no pickle):
- `wrench` (N, 6) float64: Fx, Fy, Fz [N], Mx, My, Mz [N·m] at the end of the probe;
- `offset` (N, 2) float64: commanded wrist position minus the taught pose, x, y [m] (the label;
  the hole's position with a centred grasp, see `PegInHoleEnv`'s "Starting state");
- `converged`, `inserted` (N,) bool; `probe_seed` (N,) int64; `duration_s` (N,) float64;
- `contact_start_s` (N,) float64: first contact since the probe began [s] (NaN: none),
  `contact_time_stop` (N,) bool: the probe was ended by the `contact_time` stop rule, and
  `variant` (N, K) float64: the task variant each probe ran under (drawn per probe by a
  `variation` config), columns named by `meta["variant_names"]` with their units (all three
  optional: files written before they existed lack them);
- optional `hole_xy` (N, 2) float64: where the hole stood for each probe, x, y [m] from its
  nominal position, only in a collection that moves the hole (`hole_region_m`);
- optional `trace_wrench` (N, T, 6) float32, `trace_time_s` (N, T) float32 and `trace_length`
  (N,) int64: each probe's wrench at `trace_rate_hz` (28 Hz, or 280 Hz = every control tick,
  which serves every prefix length of the transient study), zero-padded;
- `meta`: a JSON string with schema_version, package version, the full resolved config, its
  hash, seed, creation time, n_probes, and a SHA-256 of every array (tamper check).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import closing
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from learners.runtime.process_pool import SpawnPool, worker_count
from learners.runtime.versions import package_version, software_versions
from peg_env.atomic_io import write_text_atomic
from peg_env.config import PegInHoleConfig, build_config
from peg_env.npz_format import (
    NpzFileError,
    NpzLayout,
    array_sha256,
    json_field,
    read_npz,
    write_npz,
)

SCHEMA_VERSION = 1
CHUNK_SIZE = 25  # probes per atomically written chunk
TRACE_RATE_HZ = 28.0  # Hz, sample rate of stored traces (every 10th control tick at 280 Hz)
ARRAY_KEYS = ("wrench", "offset", "converged", "inserted", "probe_seed", "duration_s")
TRACE_KEYS = ("trace_wrench", "trace_time_s", "trace_length")
OPTIONAL_KEYS = ("contact_start_s", "contact_time_stop", "variant")


class DatasetError(NpzFileError):
    """A dataset or partial-collection file that is missing, malformed or tampered with."""


# What a chunk of a collection holds; the assembled dataset adds its `meta` record.
_CHUNK_KEYS: dict[str, tuple[str, int]] = {
    "wrench": ("f", 2), "offset": ("f", 2), "converged": ("b", 1), "inserted": ("b", 1),
    "probe_seed": ("i", 1), "duration_s": ("f", 1)}
_OPTIONAL_KEYS: dict[str, tuple[str, int]] = {
    "contact_start_s": ("f", 1), "contact_time_stop": ("b", 1), "variant": ("f", 2),
    "trace_wrench": ("f", 3), "trace_time_s": ("f", 2), "trace_length": ("i", 1),
    "hole_xy": ("f", 2)}
CHUNK_LAYOUT = NpzLayout(kind="collection chunk", keys=_CHUNK_KEYS, optional=_OPTIONAL_KEYS,
                         error=DatasetError)
DATASET_LAYOUT = NpzLayout(kind="dataset", keys={**_CHUNK_KEYS, "meta": ("U", 0)},
                           optional=_OPTIONAL_KEYS, error=DatasetError)


@dataclass(frozen=True)
class CollectionPlan:
    """Everything that determines a collection's content."""

    offsets: NDArray[np.float64]  # (N, 2) m
    probe_seeds: NDArray[np.int64]  # (N,)
    seed: int
    config: PegInHoleConfig
    traces: bool
    chunk_size: int = CHUNK_SIZE
    trace_rate_hz: float = TRACE_RATE_HZ  # Hz, sample rate of stored traces
    hole_xy: NDArray[np.float64] | None = None  # (N, 2) m, the hole per probe; None: nominal

    @property
    def n_probes(self) -> int:
        return int(self.offsets.shape[0])

    def chunks(self) -> list[range]:
        return [range(i, min(i + self.chunk_size, self.n_probes))
                for i in range(0, self.n_probes, self.chunk_size)]

    def fingerprint(self) -> str:
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(self.offsets).tobytes())
        h.update(np.ascontiguousarray(self.probe_seeds).tobytes())
        h.update(json.dumps(self.config.to_dict(), sort_keys=True).encode())
        h.update(f"{self.traces}/{self.chunk_size}".encode())
        if self.traces and self.trace_rate_hz != TRACE_RATE_HZ:  # older plans stay resumable
            h.update(f"/{self.trace_rate_hz}".encode())
        if self.hole_xy is not None:  # plans at the nominal hole keep their fingerprint
            h.update(b"hole_xy" + np.ascontiguousarray(self.hole_xy).tobytes())
        return h.hexdigest()


def uniform_plan(config: PegInHoleConfig, n_probes: int, seed: int, traces: bool = False,
                 chunk_size: int = CHUNK_SIZE, trace_rate_hz: float = TRACE_RATE_HZ,
                 hole_region_m: tuple[float, float] | None = None) -> CollectionPlan:
    """The paper's plan: offsets drawn independently from U[-R, R] on x and y.

    `hole_region_m` (m, full width x and depth y of a rectangle centred on the nominal hole):
    also draw the hole's position per probe, uniformly over it, and reset each probe there as
    the moving-hole protocol resets its episodes (`reset(options={"hole_xy": ...})`; its region
    is `ProtocolConfig.region_x_m, region_y_m`, 0.12 x 0.10 m). On an arm the wrench at a given
    offset depends on where the hole is, so a model trained at the nominal hole alone has not
    seen the region. The positions are drawn after the offsets and probe seeds, which stay
    those of the nominal plan; None (the default) keeps the hole nominal and the plan as it was.
    """
    if n_probes < 1:
        raise ValueError(f"n_probes must be >= 1, got {n_probes}")
    rng = np.random.default_rng(seed)
    r = config.episode.offset_range_m
    offsets = rng.uniform(-r, r, size=(n_probes, 2))
    plan = explicit_plan(config, offsets, seed, traces, rng, chunk_size, trace_rate_hz)
    if hole_region_m is None:
        return plan
    region = np.asarray(hole_region_m, dtype=float)
    if region.shape != (2,) or not np.all(np.isfinite(region)) or np.any(region < 0):
        raise ValueError(f"hole_region_m must be two finite widths >= 0 in metres (x, y), got "
                         f"{hole_region_m!r}")
    holes = rng.uniform(-region / 2, region / 2, size=(n_probes, 2))
    return replace(plan, hole_xy=holes)


def explicit_plan(config: PegInHoleConfig, offsets: NDArray[np.float64], seed: int,
                  traces: bool = False, rng: np.random.Generator | None = None,
                  chunk_size: int = CHUNK_SIZE, trace_rate_hz: float = TRACE_RATE_HZ
                  ) -> CollectionPlan:
    """A plan over given offsets (e.g. a sweep along y at fixed x)."""
    offsets = np.asarray(offsets, dtype=float)
    if offsets.ndim != 2 or offsets.shape[1] != 2 or not np.all(np.isfinite(offsets)):
        raise ValueError("offsets must be a finite (N, 2) array in metres")
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    rate = config.wrist.control_rate_hz
    if not 0 < trace_rate_hz <= rate or abs(rate / trace_rate_hz - round(rate / trace_rate_hz)) \
            > 1e-9:
        raise ValueError(f"trace_rate_hz must divide the control rate {rate:g} Hz "
                         f"(e.g. {rate:g} or {rate / 10:g}), got {trace_rate_hz:g}")
    rng = rng if rng is not None else np.random.default_rng(seed)
    probe_seeds = rng.integers(0, 2**31 - 1, size=offsets.shape[0], dtype=np.int64)
    return CollectionPlan(offsets, probe_seeds, seed, config, traces, chunk_size, trace_rate_hz)


# -- running probes ------------------------------------------------------------------------

_WORKER_ENV: Any = None
_WORKER_CONFIG: dict[str, Any] | None = None

ChunkJob = tuple[int, NDArray[np.float64], NDArray[np.int64], bool, float,
                 NDArray[np.float64] | None]  # index, offsets, seeds, traces, rate, holes
# Runs chunk jobs somewhere (config dict, jobs, workers) and yields (index, arrays) as they
# finish, in any order: `_run_local` here, `run_chunks_on_ray` on Ray.
ChunkRunner = Callable[[dict[str, Any], list[ChunkJob], int | None],
                       Iterable[tuple[int, dict[str, NDArray[Any]]]]]


def _worker_init(config_dict: dict[str, Any]) -> None:
    global _WORKER_ENV, _WORKER_CONFIG
    from peg_env.env import PegInHoleEnv

    _WORKER_ENV = PegInHoleEnv(build_config(config_dict, mode="hover"))
    _WORKER_CONFIG = config_dict


def run_chunk_job(config_dict: dict[str, Any], job: ChunkJob
                  ) -> tuple[int, dict[str, NDArray[Any]]]:
    """One chunk in any process (a Ray task, say): this process's env is built on first use
    and kept while the config stays the same, as a pool worker keeps its own."""
    if _WORKER_ENV is None or _WORKER_CONFIG != config_dict:
        _worker_init(config_dict)
    return _run_chunk(job)


def _run_chunk(args: ChunkJob) -> tuple[int, dict[str, NDArray[Any]]]:
    """Probe every offset of one chunk on this process's env."""
    index, offsets, seeds, traces, trace_rate_hz, holes = args
    env = _WORKER_ENV
    n = offsets.shape[0]
    out: dict[str, Any] = {
        "wrench": np.zeros((n, 6)), "offset": offsets.copy(),
        "converged": np.zeros(n, bool), "inserted": np.zeros(n, bool),
        "probe_seed": seeds.copy(), "duration_s": np.zeros(n),
        "contact_start_s": np.zeros(n), "contact_time_stop": np.zeros(n, bool),
        "variant": np.zeros((n, len(env.variant_params()))),
    }
    trace_list = []
    stride = max(1, round(env.config.wrist.control_rate_hz / trace_rate_hz))
    for i in range(n):
        options = {"offset": offsets[i]}
        if holes is not None:
            options["hole_xy"] = holes[i]
        env.reset(seed=int(seeds[i]), options=options)
        out["variant"][i] = list(env.variant_params().values())
        try:
            result = env.prober.probe(env.np_random, record=traces)
        except Exception as exc:  # an unstable probe stops the collection, naming the offset
            raise RuntimeError(f"probe at offset {offsets[i]} failed: {exc}") from exc
        out["wrench"][i] = result.wrench
        out["converged"][i] = result.converged
        out["inserted"][i] = result.inserted
        out["duration_s"][i] = result.duration_s
        out["contact_start_s"][i] = result.contact_start_s
        out["contact_time_stop"][i] = result.stop == "contact_time"
        if traces and result.trace is not None:
            trace_list.append((result.trace["time_s"][::stride], result.trace["wrench"][::stride]))
    if traces:
        length = max(len(t) for t, _ in trace_list)
        out["trace_wrench"] = np.zeros((n, length, 6), np.float32)
        out["trace_time_s"] = np.zeros((n, length), np.float32)
        out["trace_length"] = np.zeros(n, np.int64)
        for i, (t, w) in enumerate(trace_list):
            out["trace_wrench"][i, :len(t)] = w
            out["trace_time_s"][i, :len(t)] = t
            out["trace_length"][i] = len(t)
    return index, out


# -- files ---------------------------------------------------------------------------------

def _parts_dir(out: Path) -> Path:
    return out.with_name(out.name + ".parts")


def _chunk_path(parts: Path, index: int) -> Path:
    return parts / f"chunk_{index:05d}.npz"


def _variant_names(config: PegInHoleConfig) -> list[str]:
    """Column names (with units) of the `variant` array: the env's `variant_params` keys."""
    from peg_env.env import PegInHoleEnv

    return list(PegInHoleEnv(build_config(config.to_dict(), mode="hover")).variant_params())


def collect(plan: CollectionPlan, out: str | Path, workers: int | None = None,
            resume: bool = False, overwrite: bool = False,
            progress: Callable[[int, int], None] | None = None,
            runner: ChunkRunner | None = None) -> Path:
    """Run the plan, writing chunks as they finish, and assemble `out`.

    `progress(done, total)` is called after each chunk (the CLI hangs a tqdm bar on it).
    `runner` runs the chunks elsewhere (default: here or in a spawned pool of `workers`); the
    chunks, their files and the assembled file are the same whichever runs them.
    """
    out = Path(out)
    parts = _parts_dir(out)
    if out.exists() and not overwrite:
        raise FileExistsError(f"{out} exists; pass overwrite=True (--overwrite) to replace it")
    plan_file = parts / "plan.json"
    fingerprint = plan.fingerprint()
    if parts.exists():
        if not resume:
            raise FileExistsError(f"{parts} holds an unfinished collection; resume it "
                                  "(--resume) or delete the folder")
        stored = json.loads(plan_file.read_text(encoding="utf-8")) if plan_file.exists() else {}
        if stored.get("fingerprint") != fingerprint:
            raise DatasetError(f"{parts} belongs to a different collection (other seed, size, "
                               "config or traces setting); delete it or match the original")
        created = stored["created"]
    else:
        parts.mkdir(parents=True)
        created = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        write_text_atomic(plan_file, json.dumps({"fingerprint": fingerprint,
                                                  "created": created}))
    chunks = plan.chunks()
    todo = [i for i in range(len(chunks)) if not _chunk_is_valid(_chunk_path(parts, i),
                                                                 len(chunks[i]))]
    done = plan.n_probes - sum(len(chunks[i]) for i in todo)
    if progress:
        progress(done, plan.n_probes)
    for index, arrays in _run_chunks(plan, chunks, todo, workers, runner):
        write_npz(_chunk_path(parts, index), arrays)
        done += len(chunks[index])
        if progress:
            progress(done, plan.n_probes)
    _assemble(plan, parts, out, created)
    shutil.rmtree(parts)
    return out


def discard_partial(out: str | Path) -> None:
    """Delete an unfinished collection's chunks for `out` (a fresh start)."""
    parts = _parts_dir(Path(out))
    if parts.exists():
        shutil.rmtree(parts)


def _chunk_is_valid(path: Path, expected: int) -> bool:
    if not path.exists():
        return False
    try:
        arrays = read_npz(path, CHUNK_LAYOUT)
    except DatasetError:
        return False
    return all(k in arrays for k in ARRAY_KEYS + OPTIONAL_KEYS) and \
        arrays["offset"].shape[0] == expected


def _run_chunks(plan: CollectionPlan, chunks: list[range], todo: list[int],
                workers: int | None, runner: ChunkRunner | None = None
                ) -> Iterable[tuple[int, dict[str, NDArray[Any]]]]:
    jobs: list[ChunkJob] = [
        (i, plan.offsets[chunks[i].start:chunks[i].stop],
         plan.probe_seeds[chunks[i].start:chunks[i].stop], plan.traces, plan.trace_rate_hz,
         None if plan.hole_xy is None else plan.hole_xy[chunks[i].start:chunks[i].stop])
        for i in todo]
    return (runner or _run_local)(plan.config.to_dict(), jobs, workers)


def _run_local(config_dict: dict[str, Any], jobs: list[ChunkJob], workers: int | None
               ) -> Iterator[tuple[int, dict[str, NDArray[Any]]]]:
    with SpawnPool(worker_count(workers, len(jobs)), _worker_init, (config_dict,)) as pool:
        for _, chunk in pool.map_unordered(_run_chunk, jobs):
            yield chunk


def run_chunks_on_ray(config_dict: dict[str, Any], jobs: list[ChunkJob], workers: int | None
                      ) -> Iterator[tuple[int, dict[str, NDArray[Any]]]]:
    """A `ChunkRunner`: each chunk of a collection as a Ray task (inside a
    `ray_backend.session`); the chunks come back to the driver, which writes them as the local
    runner's, so the file is the same."""
    from learners.runtime import ray_backend

    tasks = ray_backend.map_unordered(run_chunk_job, [(config_dict, job) for job in jobs],
                                      ray_backend.concurrency(workers))
    try:
        with closing(tasks):  # cancel what is in flight before the session ends
            for _, result in tasks:
                yield result
    except ray_backend.TaskFailed as exc:
        raise RuntimeError(f"chunk {jobs[exc.index][0]}: {exc}") from None


def _assemble(plan: CollectionPlan, parts: Path, out: Path, created: str) -> None:
    pieces = [read_npz(_chunk_path(parts, i), CHUNK_LAYOUT) for i in range(len(plan.chunks()))]
    arrays: dict[str, NDArray[Any]] = {}
    for key in ARRAY_KEYS + OPTIONAL_KEYS:
        arrays[key] = np.concatenate([p[key] for p in pieces])
    if plan.traces:
        length = max(p["trace_wrench"].shape[1] for p in pieces)
        n = plan.n_probes
        arrays["trace_wrench"] = np.zeros((n, length, 6), np.float32)
        arrays["trace_time_s"] = np.zeros((n, length), np.float32)
        row = 0
        for p in pieces:
            m, t = p["trace_wrench"].shape[:2]
            arrays["trace_wrench"][row:row + m, :t] = p["trace_wrench"]
            arrays["trace_time_s"][row:row + m, :t] = p["trace_time_s"]
            row += m
        arrays["trace_length"] = np.concatenate([p["trace_length"] for p in pieces])
    if plan.hole_xy is not None:
        arrays["hole_xy"] = np.array(plan.hole_xy, dtype=float)
    meta = {
        "schema_version": SCHEMA_VERSION,
        "package": "pih",
        "package_version": package_version(),
        "versions": software_versions(),
        "created": created,
        "seed": plan.seed,
        "n_probes": plan.n_probes,
        "trace_rate_hz": plan.trace_rate_hz if plan.traces else None,
        "variant_names": _variant_names(plan.config),
        "config": plan.config.to_dict(),
        "config_hash": plan.config.config_hash(),
        "plan_fingerprint": plan.fingerprint(),
        "array_sha256": {k: array_sha256(v) for k, v in arrays.items()},
    }
    arrays["meta"] = np.array(json.dumps(meta, sort_keys=True))
    write_npz(out, arrays)


# -- reading -------------------------------------------------------------------------------

@dataclass(frozen=True)
class Dataset:
    """A loaded, verified collection."""

    wrench: NDArray[np.float64]
    offset: NDArray[np.float64]
    converged: NDArray[np.bool_]
    inserted: NDArray[np.bool_]
    probe_seed: NDArray[np.int64]
    duration_s: NDArray[np.float64]
    meta: dict[str, Any]
    traces: dict[str, NDArray[Any]] | None = None
    contact_start_s: NDArray[np.float64] | None = None
    contact_time_stop: NDArray[np.bool_] | None = None
    variant: NDArray[np.float64] | None = None
    hole_xy: NDArray[np.float64] | None = None  # (N, 2) m; None: every probe at the nominal hole

    def __len__(self) -> int:
        return int(self.offset.shape[0])

    @property
    def contact_mask(self) -> NDArray[np.bool_]:
        """Probes that ended resting on the surface by their stop rule, with a settled wrench
        or after the contact time (the training set)."""
        ended = self.converged if self.contact_time_stop is None else (
            self.converged | self.contact_time_stop)
        return ended & ~self.inserted


def load_dataset(path: str | Path) -> Dataset:
    """Read and verify a dataset; raises `DatasetError` naming what is wrong."""
    path = Path(path)
    arrays = read_npz(path, DATASET_LAYOUT)
    meta = json_field(arrays, "meta", path, DATASET_LAYOUT)
    del arrays["meta"]
    if meta.get("schema_version") != SCHEMA_VERSION:
        raise DatasetError(f"{path}: schema version {meta.get('schema_version')!r}, this pih "
                           f"reads {SCHEMA_VERSION}")
    digests = meta.get("array_sha256", {})
    for key, array in arrays.items():
        if digests.get(key) != array_sha256(array):
            raise DatasetError(f"{path}: array {key!r} does not match its recorded checksum "
                               "(file modified after it was written)")
    n = meta.get("n_probes")
    if any(arrays[k].shape[0] != n for k in ARRAY_KEYS):
        raise DatasetError(f"{path}: arrays disagree on the number of probes ({n})")
    traces = {k: arrays[k] for k in TRACE_KEYS if k in arrays} or None
    optional = {k: arrays.get(k) for k in (*OPTIONAL_KEYS, "hole_xy")}
    return Dataset(traces=traces, meta=meta, **optional, **{k: arrays[k] for k in ARRAY_KEYS})


def collect_once(plan: CollectionPlan, out: str | Path, workers: int | None = None,
                 resume: bool = False,
                 progress: Callable[[int, int], None] | None = None,
                 runner: ChunkRunner | None = None) -> Dataset:
    """Collect `plan` into `out` and load it; with `resume`, reuse a finished file (or finish
    its chunks), refusing one another plan (config, size, seed) produced, so a work folder left
    by a different run is never mistaken for this one's data."""
    out = Path(out)
    if not resume:
        discard_partial(out)
    if not (resume and out.exists()):
        collect(plan, out, workers=workers, resume=resume, overwrite=True, progress=progress,
                runner=runner)
    dataset = load_dataset(out)
    if dataset.meta.get("plan_fingerprint") != plan.fingerprint():
        raise DatasetError(f"{out} was collected with another configuration, size or seed; "
                           "delete it, use another work folder, or run without resume")
    return dataset
