"""The pickle-free ``.npz`` file format of :class:`learners.gp.MisalignmentModel`.

``save_model`` writes a plain ``.npz`` (floats, ints, JSON strings) atomically; ``load_model``
reads it with ``allow_pickle=False``, validates it and refits the GPs from the stored
hyper-parameters (``optimizer=None``), which reproduces the saved model's predictions bit for bit
(same library versions and BLAS).

A file is refused with :class:`ModelFileError` unless it holds exactly the keys of
``FILE_LAYOUT``, each with the listed dtype kind and number of dimensions (so object arrays,
which need pickle, are never read), the format tag and ``SCHEMA_VERSION``, JSON-object metadata,
finite numbers, consistent shapes, parameters this version of the model accepts and kernels whose
hyper-parameter structure matches the rebuilt ones. If the caller expects a configuration hash
and the file's ``metadata["config_hash"]`` differs, :class:`ConfigHashMismatchError` is raised,
or with ``force=True`` a ``UserWarning``.

This module knows the model only through its parameters (``get_params``, ``_check_params``),
kernel builders (``_gpr_kernel``, ``_gpc_kernel``), fitted attributes and ``_refit``; it does not
import :mod:`learners.gp` (which imports it), so the model class is passed to ``load_model``.
"""

from __future__ import annotations

import json
import os
import warnings
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import sklearn
from sklearn.gaussian_process.kernels import Kernel

from peg_env.atomic_io import savez_atomic

__all__ = [
    "SCHEMA_VERSION",
    "AXES",
    "N_WRENCH",
    "FILE_LAYOUT",
    "ModelFileError",
    "ConfigHashMismatchError",
    "save_model",
    "read_metadata",
    "load_model",
]

SCHEMA_VERSION = 1
#: Inputs are 6-D wrenches [Fx, Fy, Fz, Mx, My, Mz]; outputs one offset per axis.
N_WRENCH = 6
AXES = ("x", "y")
FORMAT_TAG = "pih.learners.gp.MisalignmentModel"

# Every key of a saved file with its required dtype kind and number of dimensions. Anything else
# (extra keys, object arrays, wrong dtype) makes ``load_model`` refuse the file.
FILE_LAYOUT: dict[str, tuple[str, int]] = {
    "format": ("U", 0),
    "schema_version": ("i", 0),
    "W_train": ("f", 2),
    "D_train": ("f", 2),
    "x_mean": ("f", 1),
    "x_scale": ("f", 1),
    "params_json": ("U", 0),
    "kernels_json": ("U", 0),
    "metadata_json": ("U", 0),
    **{f"gpr_theta_{a}": ("f", 1) for a in AXES},
    **{f"gpc_theta_{a}": ("f", 1) for a in AXES},
    **{f"gpc_train_idx_{a}": ("i", 1) for a in AXES},
}


class ModelFileError(ValueError):
    """A saved model file is unreadable, tampered with, or of an unsupported layout."""


class ConfigHashMismatchError(ModelFileError):
    """The file was produced under a different configuration than the caller expects."""


def _kernel_structure(kernel: Kernel) -> dict[str, Any]:
    """JSON-able description used to check that a stored theta matches the rebuilt kernel."""
    return {
        "repr": repr(kernel),
        "hyperparameters": [
            {"name": h.name, "n_elements": int(h.n_elements), "fixed": bool(h.fixed)}
            for h in kernel.hyperparameters
        ],
        "theta_is_natural_log": True,
    }


# ------------------------------------------------------------------------------------ writing
def save_model(
    model: Any, path: str | os.PathLike[str], metadata: Mapping[str, Any] | None = None
) -> Path:
    """Write a fitted model as a pickle-free ``.npz`` atomically (temp file, then os.replace)."""
    model._check_fitted()
    path = Path(path)
    meta_json = json.dumps(dict(metadata or {}), sort_keys=True, default=_json_default)
    kernels = {
        **{
            f"gpr_{a}": _kernel_structure(g.kernel_)
            for a, g in zip(AXES, model.regressors_, strict=True)
        },
        **{
            f"gpc_{a}": _kernel_structure(g.kernel_)
            for a, g in zip(AXES, model.classifiers_, strict=True)
        },
        "versions": {"sklearn": sklearn.__version__, "numpy": np.__version__},
    }
    arrays: dict[str, np.ndarray] = {
        "format": np.array(FORMAT_TAG),
        "schema_version": np.array(SCHEMA_VERSION, dtype=np.int64),
        "W_train": model.W_train_,
        "D_train": model.D_train_,
        "x_mean": model.x_mean_,
        "x_scale": model.x_scale_,
        "params_json": np.array(json.dumps(model.get_params(), sort_keys=True)),
        "kernels_json": np.array(json.dumps(kernels, sort_keys=True)),
        "metadata_json": np.array(meta_json),
    }
    for a, g in zip(AXES, model.regressors_, strict=True):
        arrays[f"gpr_theta_{a}"] = np.asarray(g.kernel_.theta, dtype=np.float64)
    for i, (a, g) in enumerate(zip(AXES, model.classifiers_, strict=True)):
        arrays[f"gpc_theta_{a}"] = np.asarray(g.kernel_.theta, dtype=np.float64)
        arrays[f"gpc_train_idx_{a}"] = np.asarray(model.gpc_train_idx_[i], dtype=np.int64)
    assert set(arrays) == set(FILE_LAYOUT)

    return savez_atomic(path, arrays, compressed=True)


def _json_default(obj: Any) -> Any:
    """Let numpy scalars/arrays in metadata serialise as plain JSON."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"metadata value of type {type(obj).__name__} is not JSON serialisable")


# ------------------------------------------------------------------------------------ reading
def read_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Metadata of a saved model without refitting (validates the file layout)."""
    return _read_file(Path(path))[1]


def _check_config_hash(
    path: Path, metadata: Mapping[str, Any], expected_config_hash: str | None, force: bool
) -> None:
    """Refuse (or with ``force`` warn about) a file trained under another configuration."""
    stored_hash = metadata.get("config_hash")
    if expected_config_hash is not None and stored_hash != expected_config_hash:
        msg = (
            f"{path}: model was trained with config_hash={stored_hash!r}, expected "
            f"{expected_config_hash!r}; retrain or pass force=True"
        )
        if not force:
            raise ConfigHashMismatchError(msg)
        warnings.warn(msg + " (force=True: loading anyway)", UserWarning, stacklevel=4)


def load_model(
    path: str | os.PathLike[str],
    model_cls: type,
    expected_config_hash: str | None = None,
    force: bool = False,
    n_jobs: int | None = None,
) -> Any:
    """Rebuild a ``model_cls`` saved by :func:`save_model`; refuses foreign, tampered or
    config-mismatched files (see the module docstring). ``n_jobs`` overrides the stored value
    (it does not change the result).
    """
    path = Path(path)
    arrs, metadata = _read_file(path)
    _check_config_hash(path, metadata, expected_config_hash, force)

    params = _parse_json(arrs, "params_json", path)
    if not isinstance(params, dict):
        raise ModelFileError(f"{path}: params_json is not an object")
    known = set(model_cls().get_params())
    if set(params) != known:
        raise ModelFileError(
            f"{path}: stored parameters {sorted(set(params) ^ known)} do not match this "
            f"version of {model_cls.__name__}"
        )
    for k, v in params.items():
        if k.endswith("_bounds") and isinstance(v, list):
            params[k] = tuple(v)
    if n_jobs is not None:
        params["n_jobs"] = n_jobs
    model = model_cls(**params)
    try:
        model._check_params()
    except ValueError as exc:
        raise ModelFileError(f"{path}: invalid stored parameters: {exc}") from exc

    kernels = _parse_json(arrs, "kernels_json", path)
    W, D = arrs["W_train"], arrs["D_train"]
    n = W.shape[0]
    if W.shape[1:] != (N_WRENCH,) or D.shape != (n, len(AXES)) or n < 10:
        raise ModelFileError(f"{path}: inconsistent training data shapes {W.shape}, {D.shape}")
    for key in ("x_mean", "x_scale"):
        if arrs[key].shape != (N_WRENCH,):
            raise ModelFileError(f"{path}: {key} has shape {arrs[key].shape}")
    for key, arr in arrs.items():
        if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            raise ModelFileError(f"{path}: {key} contains NaN or inf")
    if not np.all(arrs["x_scale"] > 0):
        raise ModelFileError(f"{path}: x_scale must be positive")

    gpr_thetas, gpc_thetas, gpc_idx = [], [], []
    for i, a in enumerate(AXES):
        for kind, kernel, store in (
            ("gpr", model._gpr_kernel(), gpr_thetas),
            ("gpc", model._gpc_kernel(), gpc_thetas),
        ):
            theta = arrs[f"{kind}_theta_{a}"]
            want = _kernel_structure(kernel)["hyperparameters"]
            got = kernels.get(f"{kind}_{a}", {}) if isinstance(kernels, dict) else {}
            if got.get("hyperparameters") != want or theta.shape != kernel.theta.shape:
                raise ModelFileError(
                    f"{path}: stored {kind}_{a} kernel does not match the rebuilt kernel "
                    f"{kernel!r}"
                )
            store.append(theta.astype(np.float64))
        idx = arrs[f"gpc_train_idx_{a}"].astype(np.int64)
        if idx.size < 2 or idx.min() < 0 or idx.max() >= n or np.any(D[idx, i] == 0.0):
            raise ModelFileError(f"{path}: gpc_train_idx_{a} is invalid")
        gpc_idx.append(idx)

    model.x_mean_ = arrs["x_mean"].astype(np.float64)
    model.x_scale_ = arrs["x_scale"].astype(np.float64)
    model.W_train_ = W.astype(np.float64)
    model.D_train_ = D.astype(np.float64)
    model.gpc_train_idx_ = gpc_idx
    model.fit_warnings_ = []
    model.metadata_ = metadata
    model._refit(gpr_thetas, gpc_thetas)
    return model


def _parse_json(arrs: dict[str, np.ndarray], key: str, path: Path) -> Any:
    try:
        return json.loads(str(arrs[key][()]))
    except json.JSONDecodeError as exc:
        raise ModelFileError(f"{path}: {key} is not valid JSON: {exc}") from exc


def _read_file(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read and layout-check a model file: exact key set, dtype kinds, ndim, schema version."""
    if not path.is_file():
        raise ModelFileError(f"{path}: no such model file")
    try:
        npz = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ModelFileError(f"{path}: not a readable model .npz file ({exc})") from exc
    if not isinstance(npz, np.lib.npyio.NpzFile):
        raise ModelFileError(f"{path}: expected an .npz archive, found a bare array")
    arrs: dict[str, np.ndarray] = {}
    with npz:
        keys = set(npz.files)
        missing, extra = set(FILE_LAYOUT) - keys, keys - set(FILE_LAYOUT)
        if missing or extra:
            raise ModelFileError(
                f"{path}: unexpected file layout (missing keys {sorted(missing)}, "
                f"unexpected keys {sorted(extra)})"
            )
        for key, (kind, ndim) in FILE_LAYOUT.items():
            try:
                arr = npz[key]
            except ValueError as exc:
                if "pickle" in str(exc):  # object arrays need pickle: never allowed
                    raise ModelFileError(
                        f"{path}: array {key!r} cannot be read without pickle (object dtype); "
                        "refusing to load it"
                    ) from exc
                raise ModelFileError(f"{path}: array {key!r} is corrupt ({exc})") from exc
            except (OSError, EOFError, zipfile.BadZipFile, zlib.error, KeyError) as exc:
                raise ModelFileError(f"{path}: array {key!r} is corrupt ({exc})") from exc
            if arr.dtype.kind != kind or arr.ndim != ndim:
                raise ModelFileError(
                    f"{path}: array {key!r} has dtype {arr.dtype} / ndim {arr.ndim}, expected "
                    f"kind {kind!r} / ndim {ndim}"
                )
            arrs[key] = arr
    if str(arrs["format"][()]) != FORMAT_TAG:
        raise ModelFileError(f"{path}: not a {FORMAT_TAG} file (format={arrs['format'][()]!r})")
    version = int(arrs["schema_version"][()])
    if version != SCHEMA_VERSION:
        raise ModelFileError(
            f"{path}: schema version {version} is not supported (this code reads {SCHEMA_VERSION})"
        )
    metadata = _parse_json(arrs, "metadata_json", path)
    if not isinstance(metadata, dict):
        raise ModelFileError(f"{path}: metadata_json is not a JSON object")
    return arrs, metadata
