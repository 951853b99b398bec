"""What each GP of `benchmarks.arm_table` makes of each training set's wrenches (issue 22).

`python -m benchmarks.arm_gp_inputs [--work runs/arm_table] [--out results/arm/GP_INPUTS.md]`
reads the three 1,200-probe sets and models `benchmarks.arm_table` leaves in WORK (`nominal`:
arm, hole at its nominal position; `region`: arm, hole drawn over the moving-hole region;
`wrist`: the Cartesian wrist) and, for every (model, probe set) pair, on the set's contact
probes (a model on its own set: the held-out quarter `pih train` kept out, the same split),
reports what decides the policies' actions:

- RMSE of the predicted offset and sign accuracy per axis (the labels are the true offsets);
- the share of probes whose wrench lies outside the model's training range on some component
  it reads (beyond the training set's min or max), and the median of the largest standardised
  component |w - mean| / scale (the GP's own scaling; 1 = one training std);
- the share where gp-regression does not trust its mean on some axis (predictive std >
  `GPRegressionPolicy.max_std_m`, 2 mm) and so takes the classifier's sign step, as gp-sign
  does: where that holds on both axes the two policies act alike;
- the share where the classifier is unsure on both axes (P(positive) within 0.5 ± 0.1).

It also splits the `region` set's probes by how far the hole stood from its nominal position:
probe duration (s of simulated time) and the share that converged (the GAC's quasi-steady
test; the rest ran to `probe.timeout_s` or inserted), which is what makes a moving-hole episode
on the arm cost more than a known-location one.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from learners.data.collect import Dataset, load_dataset
from learners.data.splits import split_indices
from learners.models.gp import MisalignmentModel
from learners.policies.core import GPRegressionPolicy
from peg_env.atomic_io import write_text_atomic

SETS = ("nominal", "region", "wrist")
MAX_STD_M = GPRegressionPolicy.__init__.__defaults__[2]  # type: ignore[index]  # 2 mm
UNSURE_P = 0.1  # |P(positive) - 0.5| below this on both axes: the classifier cannot tell


def _contact(dataset: Dataset, own: bool) -> tuple[np.ndarray, np.ndarray]:
    mask = dataset.contact_mask
    W, D = dataset.wrench[mask], dataset.offset[mask]
    if own:  # the held-out quarter of `train_model`'s split (test_fraction 0.25, seed 0)
        _, test = split_indices(len(W), 0.25, 0)
        W, D = W[test], D[test]
    return W, D


def diagnose(model: MisalignmentModel, W: np.ndarray, D: np.ndarray) -> dict[str, Any]:
    """The module docstring's quantities for one model on wrenches W (N, 6), offsets D (N, 2)."""
    active = model.active_inputs_
    train = model.W_train_[:, active]
    outside = (W[:, active] < train.min(axis=0)) | (W[:, active] > train.max(axis=0))
    z = np.abs((W - model.x_mean_) / model.x_scale_)[:, active].max(axis=1)
    mean, std = model.predict_offset(W, return_std=True)
    sign = model.predict_sign(W)
    proba = model.predict_sign_proba(W)
    fallback = std > MAX_STD_M
    out: dict[str, Any] = {
        "n": int(len(W)),
        "rmse_mm": [float(1e3 * np.sqrt(np.mean((mean[:, i] - D[:, i]) ** 2))) for i in (0, 1)],
        "sign_acc": [float(np.mean(sign[:, i] == np.sign(D[:, i]))) for i in (0, 1)],
        "outside_range": float(outside.any(axis=1).mean()),
        "median_max_z": float(np.median(z)),
        "fallback_any": float(fallback.any(axis=1).mean()),
        "fallback_both": float(fallback.all(axis=1).mean()),
        "classifier_unsure_both": float((np.abs(proba - 0.5) < UNSURE_P).all(axis=1).mean()),
    }
    return out


def duration_rows(dataset: Dataset, edges: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)
                  ) -> list[str]:
    """Markdown rows: per band of scaled hole distance (max(|x| / 0.06, |y| / 0.05)), the
    probes, inserted, converged share of the non-inserted ones and probe duration."""
    assert dataset.hole_xy is not None
    scaled = np.abs(dataset.hole_xy / np.array([0.06, 0.05])).max(axis=1)
    rows = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        band = (scaled >= lo) & (scaled <= hi) if hi == edges[-1] else (scaled >= lo) & (
            scaled < hi)
        rest = band & ~dataset.inserted
        d = dataset.duration_s[band]
        rows.append(f"| {lo:.2f}-{hi:.2f} | {int(band.sum())} | "
                    f"{int(dataset.inserted[band].sum())} | "
                    f"{dataset.converged[rest].mean():.2f} | "
                    f"{np.median(d):.2f} ({np.quantile(d, 0.9):.2f}) |")
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("runs/arm_table"))
    parser.add_argument("--out", type=Path, default=Path("results/arm/GP_INPUTS.md"))
    args = parser.parse_args()
    names = [n for n in SETS if (args.work / f"model_{n}.npz").exists()]
    models = {n: MisalignmentModel.load(args.work / f"model_{n}.npz") for n in names}
    data = {n: load_dataset(args.work / f"probes_{n}.npz") for n in names}
    lines = [f"# What each GP makes of each probe set\n\nCommand: `python -m "
             f"benchmarks.arm_gp_inputs --work {args.work}` after `python -m "
             "benchmarks.arm_table` (1,200 probes per set, seed 0; a model on its own set: "
             "its held-out quarter). Std threshold: gp-regression's max_std_m "
             f"{MAX_STD_M * 1e3:g} mm.\n",
             "| model | probes of | n | RMSE x, y mm | sign acc x, y | outside training range | "
             "median max z | gp-regression falls back (any axis / both) | classifier unsure "
             "(both axes) |", "|---|---|---|---|---|---|---|---|---|"]
    for m in names:
        for d in names:
            W, D = _contact(data[d], own=m == d)
            r = diagnose(models[m], W, D)
            lines.append(
                f"| {m} | {d} | {r['n']} | {r['rmse_mm'][0]:.2f}, {r['rmse_mm'][1]:.2f} | "
                f"{r['sign_acc'][0]:.3f}, {r['sign_acc'][1]:.3f} | {r['outside_range']:.2f} | "
                f"{r['median_max_z']:.1f} | {r['fallback_any']:.2f} / {r['fallback_both']:.2f} "
                f"| {r['classifier_unsure_both']:.2f} |")
    if "region" in data and data["region"].hole_xy is not None:
        lines += ["", "Region set: probes by the hole's distance from its nominal position "
                  "(x and y scaled by the region's half-widths, 60 and 50 mm: 1 = its edge)", "",
                  "| scaled distance | probes | inserted | converged of the rest | probe s "
                  "median (90 %) |", "|---|---|---|---|---|"]
        lines += duration_rows(data["region"])
    text = "\n".join(lines) + "\n"
    write_text_atomic(args.out, text)
    print(text)


if __name__ == "__main__":
    main()
