"""`pih train`: fit the GP misalignment models on a collected dataset, with held-out metrics.

Only probes that ended resting on the surface (converged, or stopped at the contact time; not
inserted: `Dataset.contact_mask`) are used, the rest counted as excluded: a probe that
inserts ends the episode and never reaches a policy, so its (contact-free) wrench is not an
input the models will see.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from learners.data.collect import Dataset
from learners.data.splits import split_indices
from learners.models.gp import MisalignmentModel
from learners.runtime.versions import software_versions

__all__ = ["split_indices", "train_model", "save_trained", "recipe_digest"]

#: Parameters left out of the recipe: how fast a model is fitted (n_jobs, blas_threads), and
#: the training seed (random_state), which every stage store already names on its own.
_SPEED_PARAMS = ("n_jobs", "blas_threads", "random_state")


def recipe_digest(**model_params: Any) -> str:
    """Eight hex digits naming what `train_model` fits with these parameters (the defaults when
    none are given): a stage store keyed by data alone would otherwise hand back a model
    trained by an older recipe (issue 21's input floor, now the default, changed every GP's
    predictions)."""
    params = {k: v for k, v in MisalignmentModel(**model_params).get_params().items()
              if k not in _SPEED_PARAMS}
    text = json.dumps(params, sort_keys=True, default=list)
    return hashlib.sha256(text.encode()).hexdigest()[:8]


def train_model(dataset: Dataset, test_fraction: float = 0.25, seed: int = 0,
                **model_params: Any) -> tuple[MisalignmentModel, dict[str, Any]]:
    """Fit on a random (1 - test_fraction) of the contact probes; metrics on the rest."""
    mask = dataset.contact_mask
    W, D = dataset.wrench[mask], dataset.offset[mask]
    if len(W) < 20:
        raise ValueError(f"only {len(W)} contact probes in the dataset; need at least 20")
    train, test = split_indices(len(W), test_fraction, seed)
    model = MisalignmentModel(random_state=seed, **model_params)
    start = time.perf_counter()
    model.fit(W[train], D[train])
    fit_s = time.perf_counter() - start
    metrics = model.evaluate(W[test], D[test])
    metrics.update(n_train=int(len(train)), n_test=int(len(test)), fit_time_s=fit_s,
                   n_excluded_inserted=int(np.sum(dataset.inserted)),
                   n_excluded_unconverged=int(np.sum(~mask & ~dataset.inserted)))
    return model, metrics


def save_trained(model: MisalignmentModel, metrics: dict[str, Any], dataset: Dataset,
                 path: str | Path) -> Path:
    meta = {"config_hash": dataset.meta["config_hash"], "config": dataset.meta["config"],
            "dataset": {k: dataset.meta[k] for k in ("seed", "n_probes", "created",
                                                     "plan_fingerprint")},
            "held_out_metrics": metrics, "versions": software_versions()}
    return model.save(path, metadata=meta)
