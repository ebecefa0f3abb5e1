"""ATRV-mini stereo stages: numba kernels vs OpenCV, and the whole vision chain on one stereo pair.

``rows()`` gives ``(name, our seconds, reference seconds)`` for ``benchmarks/atrv.py``'s table;
``chain()`` the stereo pairs per second through threshold -> gauss -> moravec -> correspond ->
range (pure functions, one core, no messages). Medians over repeats measured in this process;
ratios swing from run to run (shared 2-core VM), so compare the ratio, not the seconds.

Run: ``.venv/bin/python benchmarks/atrv_stereo.py``
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from plugins.stereo.correspond import correlation_map, correspond_regions, match_points  # noqa: E402
from plugins.stereo.range_uncalibrated import estimate_range  # noqa: E402

W, H = 320, 240


def _median(fn, repeats: int) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def _texture(seed: int = 0) -> np.ndarray:
    import cv2

    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur(rng.integers(0, 256, (H, W), dtype=np.uint8), (3, 3), 0)


def rows(repeats: int = 300) -> list[tuple[str, float, float]]:
    """(kernel, numba s, OpenCV s) rows on 320x240 images."""
    import cv2

    left = _texture(0)
    right = np.roll(left, -8, axis=1)
    templ = right[100:109, 150:159].copy()
    out = []
    ours = _median(lambda: correlation_map(left, templ), repeats)
    ref = _median(lambda: cv2.matchTemplate(left, templ, cv2.TM_CCORR_NORMED), repeats)
    out.append(("TM_CCORR_NORMED 9x9 map (Eq. 6) vs matchTemplate", ours, ref))
    rng = np.random.default_rng(1)
    pts = np.stack([rng.integers(50, W - 50, 16), rng.integers(10, H - 10, 16)], 1).astype(np.float64)
    for dyr in (0, 2):
        def ref_calls(dyr=dyr):
            for u, v in pts.astype(int):
                win = left[v - dyr - 4 : v + dyr + 5, u - 44 : u + 45]
                res = cv2.matchTemplate(win, right[v - 4 : v + 5, u - 4 : u + 5], cv2.TM_CCORR_NORMED)
                cv2.minMaxLoc(res)

        ours = _median(lambda dyr=dyr: match_points(left, right, pts, min_disparity=-40, max_disparity=40,
                                                      dy_range=dyr), repeats)
        out.append((f"16 points x +-40 px, dy +-{dyr}, one call vs 16 matchTemplate", ours, _median(ref_calls, repeats)))
    return out


def synthetic_pair(disparity: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """A yellow box on a grey-blue floor, seen by a parallel rig (right image shifted by d px)."""
    img = np.empty((H, W, 3), np.uint8)
    img[:] = (140, 120, 110)  # BGR background
    img[H // 2 :] = (150, 135, 125)
    left, right = img.copy(), img.copy()
    left[90:170, 130 + disparity : 210 + disparity] = (20, 210, 230)  # yellow (low Cb)
    right[90:170, 130:210] = (20, 210, 230)
    return left, right


def chain(repeats: int = 300, rounds: int = 5) -> float:
    """Stereo pairs per second through the whole ATRV vision chain, or NaN if stages are missing.

    ``rounds`` medians of ``repeats`` pairs each, interleaved in this process; prints their range
    and returns the median of the round medians (the shared 2-core VM swings between rounds).
    """
    try:
        from plugins.colour.threshold import threshold_image
        from plugins.features.gauss import gauss_filter_mask
        from plugins.features.moravec import interest_points
        from plugins.stereo.geometry import two_objects_gap
    except ImportError as exc:
        print(f"atrv_stereo.chain: the colour/feature stages are not importable yet ({exc}); skipped")
        return float("nan")
    left, right = synthetic_pair()
    hfov = math.radians(48.8)

    labels = [100]  # what colour.threshold declares for yellow; the Gauss plugin passes the declared labels

    def once():
        ml = gauss_filter_mask(threshold_image(left), labels=labels)
        mr = gauss_filter_mask(threshold_image(right), labels=labels)
        # features.moravec_stereo's split_objects: each its own quadrants when both masks hold exactly two
        gl = two_objects_gap(ml, 0, 3)
        gr = two_objects_gap(mr, 0, 3) if gl is not None else None
        gl, gr = (gl, gr) if gr is not None else (None, None)
        pl, sl, rl = interest_points(ml, split_u=gl)
        pr, sr, rr = interest_points(mr, split_u=gr)
        lp, rp, _, _ = correspond_regions(pl, sl, pr, sr, ml, mr, left_region=rl, right_region=rr)
        return estimate_range(lp, rp, rig="parallel", baseline_m=0.45, hfov_rad=hfov, width=W, mode="auto",
                              left_mask=ml, right_mask=mr, label=100)  # the pipeline's combine: auto

    est = once()
    if not est.get("valid"):
        print(f"atrv_stereo.chain: the synthetic pair gave no range ({est.get('reason')})")
    for _ in range(50):
        once()
    rates = sorted(1.0 / _median(once, repeats) for _ in range(rounds))
    print(f"atrv_stereo.chain: {rounds} rounds x {repeats} pairs: {rates[0]:.0f} .. {rates[-1]:.0f} pairs/s")
    return float(np.median(rates))


def main() -> None:
    import cv2

    print(f"OpenCV {cv2.__version__}, {cv2.getNumThreads()} OpenCV threads; numba kernels single-threaded")
    print(f"{'kernel':62s} {'ours ms':>9s} {'ref ms':>9s} {'ratio':>7s}")
    for name, ours, ref in rows():
        print(f"{name:62s} {ours * 1e3:9.4f} {ref * 1e3:9.4f} {ours / ref:7.2f}")
    cv2.setNumThreads(1)
    for name, ours, ref in rows():
        print(f"{name + ' (OpenCV 1 thread)':62s} {ours * 1e3:9.4f} {ref * 1e3:9.4f} {ours / ref:7.2f}")
    print(f"\nwhole chain (threshold -> gauss -> moravec -> correspond -> range): {chain():.0f} stereo pairs/s")


if __name__ == "__main__":
    main()
