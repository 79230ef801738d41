"""Do the images tell the places apart? Leave-one-out predictives of each image.

For every image of a home (the SIGVerse teaching points with a GoogLeNet file), the log
predictive of :class:`~spcoae_torch.models.vision_features.VisionFeatures` (``p(f | slot)``,
Eq. of its module docstring) under four slots:

- ``new``: an empty slot (the prior);
- ``own``: the other images of its place (14 of them);
- ``best_other``: the images of another place, the most probable one;
- ``pooled``: every other image of the home, all places in one slot.

``own − best_other > 0`` says the images identify their place; ``pooled − own > 0`` says an
image is better explained by one slot for the whole home than by its own place, which pulls
the filter towards merging concepts whenever the words let it (a word shared by two places
costs nothing to merge; two different words cost about ``log 2`` nats per observation).

    python -m spcoae_torch.experiments.image_margins [--homes FOLDER] [--total 1] \
        [--alpha 0.1] [--places]

prints, per home, the share of images with ``own > best_other`` and with ``pooled > own`` and
the mean margins (``--places``: the mean of each column per place).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from spcoae_torch.experiments.homes import quiet_environment
from spcoae_torch.models.vision_features import VisionFeatures

COLUMNS = ("new", "own", "best_other", "pooled")


def image_margins(
    images: torch.Tensor, place_of: Sequence[int], component: VisionFeatures
) -> dict[str, np.ndarray]:
    """``{column: [N]}`` log predictives of each of the ``N`` encoded ``images [N, E]`` (module
    docstring), with ``place_of [N]`` their places."""
    place = torch.as_tensor(np.unique(np.asarray(place_of), return_inverse=True)[1])
    P = int(place.max()) + 1
    totals = torch.zeros(P, images.shape[1], dtype=images.dtype).index_add_(0, place, images)
    own = totals[place] - images  # [N, E]: the other images of its place
    pooled = images.sum(0) - images  # every other image of the home
    slots = torch.cat(
        [
            torch.zeros_like(own)[:, None],
            own[:, None],
            pooled[:, None],
            totals.expand(len(images), -1, -1),
        ],
        dim=1,
    )  # [N, 3 + P, E]: each image is a "particle" with its own slots
    scores = component.log_predictive({"counts": slots}, images)  # [N, 3 + P]
    others = scores[:, 3:].masked_fill(torch.nn.functional.one_hot(place, P).bool(), -torch.inf)
    return {
        "new": scores[:, 0].numpy(),
        "own": scores[:, 1].numpy(),
        "best_other": others.amax(-1).numpy(),
        "pooled": scores[:, 2].numpy(),
    }


def home_margins(home: str, total: float | None, alpha: float) -> tuple[str, list[str], dict]:
    """A SIGVerse home's (teaching mode) name, the place name of each image, and
    :func:`image_margins` of its images."""
    env = quiet_environment(home, "teaching")
    component = VisionFeatures(alpha=alpha, total=total)
    paths = env.extras["features_path"]
    points = [a for a, path in enumerate(paths) if path is not None]
    kw = {"device": torch.device("cpu"), "dtype": torch.float64}
    images = torch.stack([component.encode(paths[a], **kw) for a in points])
    place_of = env.place_of[points]
    names = [env.place_names[p] for p in place_of]
    return env.name, names, image_margins(images, place_of, component)


def main(argv: list[str] | None = None) -> None:
    from spcoae_torch.paths import sigverse_root

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--homes", default=None, help="the SIGVerse folder (default: SPCOAE_SIGVERSE)")
    p.add_argument("--total", type=float, default=1.0, help="VisionFeatures' total (default 1)")
    p.add_argument("--alpha", type=float, default=0.1, help="VisionFeatures' alpha (default 0.1)")
    p.add_argument("--places", action="store_true", help="also the mean per place")
    args = p.parse_args(argv)
    root = Path(sigverse_root() if args.homes is None else args.homes)
    homes = sorted(str(f) for f in root.glob("3LDK_*") if f.is_dir())
    print(f"VisionFeatures(total={args.total}, alpha={args.alpha}), log predictives in nats\n")
    print("| home | images | own > best other | pooled > own | own − best other | pooled − own |")
    print("|---|---:|---:|---:|---:|---:|")
    per_place = []
    for home in homes:
        name, places, m = home_margins(home, args.total, args.alpha)
        identify, pooled = m["own"] - m["best_other"], m["pooled"] - m["own"]
        print(
            f"| {name} | {len(places)} | {np.mean(identify > 0):.0%} | {np.mean(pooled > 0):.0%} "
            f"| {np.mean(identify):+.2f} | {np.mean(pooled):+.2f} |"
        )
        for place in dict.fromkeys(places):
            mine = np.array([q == place for q in places])
            per_place.append((name, place, {k: float(v[mine].mean()) for k, v in m.items()}))
    if args.places:
        print("\n| home | place | new | own | best other | pooled |")
        print("|---|---|---:|---:|---:|---:|")
        for name, place, mean in per_place:
            print(f"| {name} | {place} | " + " | ".join(f"{mean[c]:.2f}" for c in COLUMNS) + " |")


if __name__ == "__main__":
    main()
