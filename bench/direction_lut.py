"""Direction interpolation: LUT lookup vs direct cubic-RBF evaluation vs nearest sample (accuracy and speed)."""

from __future__ import annotations

import time

import numpy as np

from strata.model import direction_lut as dl
from strata.model.octahedral import DOMAINS


def directions(rng: np.random.Generator, n: int, domain: str) -> np.ndarray:
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    if domain == "hemisphere":
        d[:, 2] = np.abs(d[:, 2])
    return d


def smooth(d: np.ndarray) -> np.ndarray:
    x, y, z = d.T
    return np.stack([0.3 + x * y + 0.5 * z * z - 0.4 * x + y * z, np.cos(2 * x) + y * y * z], axis=1)


def seconds(f, *args) -> tuple[float, np.ndarray]:
    t = time.perf_counter()
    out = f(*args)
    return time.perf_counter() - t, out


def main() -> None:
    rng = np.random.default_rng(0)
    for domain in DOMAINS:
        d, q = directions(rng, 60, domain), directions(rng, 20000, domain)
        rbf = dl.fit(d, smooth(d))
        truth = smooth(q)
        for r in (32, 64, 128):
            lut = dl.build_lut(rbf, r, domain)
            runs = [("direct", dl.direct, (rbf, q)), ("lut", dl.lookup, (lut, q)),
                    ("nearest", dl.nearest_sample, (rbf, q))]
            e = {name: np.sqrt(np.mean((f(*a) - truth) ** 2)) for name, f, a in runs}
            print(f"{domain:10s} R={r:3d} held-out RMS: direct {e['direct']:.4f}  LUT {e['lut']:.4f}  "
                  f"nearest {e['nearest']:.4f}")
        # Speed: 200 samples, 8 coefficient channels, one million per-pixel queries.
        d, q = directions(rng, 200, domain), directions(rng, 10**6, domain)
        t_fit, rbf = seconds(dl.fit, d, rng.normal(size=(200, 8)))
        t_build, lut = seconds(dl.build_lut, rbf, 64, domain)
        t_lut, _ = seconds(dl.lookup, lut, q)
        t_direct, _ = seconds(dl.direct, rbf, q)
        t_near, _ = seconds(dl.nearest_sample, rbf, q)
        print(f"{domain:10s} 1e6 queries: LUT {t_lut:.3f} s, direct {t_direct:.3f} s ({t_direct / t_lut:.1f}× LUT), "
              f"nearest {t_near:.3f} s ({t_near / t_lut:.1f}× LUT); fit {t_fit * 1e3:.1f} ms, "
              f"bake 64² {t_build * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
