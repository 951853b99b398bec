"""The pickle-free ``.npz`` file format of :class:`learners.models.gp.MisalignmentModel`.

``save_model`` writes a plain ``.npz`` (floats, ints, JSON strings) atomically; ``load_model``
reads it with ``allow_pickle=False``, validates it and refits the GPs from the stored
hyper-parameters (``optimizer=None``), which reproduces the saved model's predictions bit for bit
(same library versions and BLAS).

The reading rules are :mod:`peg_env.npz_format`'s, shared by every pih ``.npz`` file; this
module declares the model's layout (``LAYOUT``) and its own checks. A file is refused with
:class:`ModelFileError` unless it holds exactly the keys of
``FILE_LAYOUT``, each with the listed dtype kind and number of dimensions (so object arrays,
which need pickle, are never read), the format tag and ``SCHEMA_VERSION``, JSON-object metadata,
finite numbers, consistent shapes, parameters this version of the model accepts and kernels whose
hyper-parameter structure matches the rebuilt ones. If the caller expects a configuration hash
and the file's ``metadata["config_hash"]`` differs, :class:`ConfigHashMismatchError` is raised,
or with ``force=True`` a ``UserWarning``.

This module knows the model only through its parameters (``get_params``, ``_check_params``),
kernel builders (``_gpr_kernel``, ``_gpc_kernel``), fitted attributes and ``_refit``; it does not
import :mod:`learners.models.gp` (which imports it), so the model class is passed to ``load_model``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import sklearn
from sklearn.gaussian_process.kernels import Kernel

from peg_env.npz_format import (
    ConfigMismatchError,
    NpzFileError,
    NpzLayout,
    check_config_hash,
    check_finite,
    json_default,
    json_field,
    read_npz,
    write_npz,
)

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
FORMAT_TAG = "pih.learners.gp.MisalignmentModel"  # format tag: unchanged by the move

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


class ModelFileError(NpzFileError):
    """A saved model file is unreadable, tampered with, or of an unsupported layout."""


class ConfigHashMismatchError(ModelFileError, ConfigMismatchError):
    """The file was produced under a different configuration than the caller expects."""


#: Keys a file may lack: files saved before issue 21's input floor read every component.
OPTIONAL_LAYOUT: dict[str, tuple[str, int]] = {"active_inputs": ("i", 1)}
#: Parameters added since the first schema, with the value that reproduces older files.
LEGACY_PARAMS: dict[str, Any] = {"input_floor": None}

LAYOUT = NpzLayout(kind="model", keys=FILE_LAYOUT, optional=OPTIONAL_LAYOUT,
                   format_tag=FORMAT_TAG, schema_version=SCHEMA_VERSION, error=ModelFileError,
                   mismatch_error=ConfigHashMismatchError)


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
    meta_json = json.dumps(dict(metadata or {}), sort_keys=True, default=json_default)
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
        "active_inputs": np.asarray(model.active_inputs_, dtype=np.int64),
    }
    for a, g in zip(AXES, model.regressors_, strict=True):
        arrays[f"gpr_theta_{a}"] = np.asarray(g.kernel_.theta, dtype=np.float64)
    for i, (a, g) in enumerate(zip(AXES, model.classifiers_, strict=True)):
        arrays[f"gpc_theta_{a}"] = np.asarray(g.kernel_.theta, dtype=np.float64)
        arrays[f"gpc_train_idx_{a}"] = np.asarray(model.gpc_train_idx_[i], dtype=np.int64)
    assert set(arrays) == set(FILE_LAYOUT) | set(OPTIONAL_LAYOUT)

    return write_npz(path, arrays, compressed=True)


# ------------------------------------------------------------------------------------ reading
def read_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Metadata of a saved model without refitting (validates the file layout)."""
    return _read_file(Path(path))[1]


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
    check_config_hash(path, LAYOUT, metadata.get("config_hash"), expected_config_hash, force,
                      stacklevel=3)

    params = json_field(arrs, "params_json", path, LAYOUT)
    if isinstance(params, dict):
        params = {**LEGACY_PARAMS, **params}
    known = set(model_cls().get_params())
    if set(params) != known:
        raise ModelFileError(
            f"{path}: stored parameters {sorted(set(params) ^ known)} do not match this "
            f"version of {model_cls.__name__}"
        )
    for k, v in params.items():
        if (k.endswith("_bounds") or k == "input_floor") and isinstance(v, list):
            params[k] = tuple(v)
    if n_jobs is not None:
        params["n_jobs"] = n_jobs
    model = model_cls(**params)
    try:
        model._check_params()
    except ValueError as exc:
        raise ModelFileError(f"{path}: invalid stored parameters: {exc}") from exc

    kernels = json_field(arrs, "kernels_json", path, LAYOUT)
    W, D = arrs["W_train"], arrs["D_train"]
    n = W.shape[0]
    if W.shape[1:] != (N_WRENCH,) or D.shape != (n, len(AXES)) or n < 10:
        raise ModelFileError(f"{path}: inconsistent training data shapes {W.shape}, {D.shape}")
    for key in ("x_mean", "x_scale"):
        if arrs[key].shape != (N_WRENCH,):
            raise ModelFileError(f"{path}: {key} has shape {arrs[key].shape}")
    check_finite(arrs, path, LAYOUT)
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

    active = arrs.get("active_inputs", np.ones(N_WRENCH, dtype=np.int64))
    if active.shape != (N_WRENCH,) or not np.isin(active, (0, 1)).all() or not active.any():
        raise ModelFileError(f"{path}: active_inputs must be {N_WRENCH} flags, one set at least")
    model.active_inputs_ = active.astype(bool)
    model.x_mean_ = arrs["x_mean"].astype(np.float64)
    model.x_scale_ = arrs["x_scale"].astype(np.float64)
    model.W_train_ = W.astype(np.float64)
    model.D_train_ = D.astype(np.float64)
    model.gpc_train_idx_ = gpc_idx
    model.fit_warnings_ = []
    model.metadata_ = metadata
    model._refit(gpr_thetas, gpc_thetas)
    return model


def _read_file(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read and layout-check a model file (`LAYOUT`); return its arrays and metadata."""
    arrs = read_npz(path, LAYOUT)
    return arrs, json_field(arrs, "metadata_json", path, LAYOUT)
