"""ATRV-mini vision kernels vs OpenCV on the same 320x240 input, measured in one process.

Run: ``.venv/bin/python benchmarks/atrv.py [--repeats N]``

Prints cold (first call: numba compile or cache load) and warm (median of N) times, and a table
``kernel | numba | reference | ratio`` with ratio = numba time / reference time (lower is better;
target <= 0.5 against OpenCV). The numba kernels run on one thread, so OpenCV does too by default
(``--cv-threads 1``): with its 2-thread pool, a parallel call (GaussianBlur) leaves the worker
spinning on the second vCPU after it returns, and the numba call interleaved right after ran at
~60 % speed (gauss5 17 -> 27 us, ratio 0.45 -> 0.75-0.85: the "bimodal" gauss row, which was the
unpinned runs; pinned to one CPU or with one OpenCV thread it never showed). Reference kernels:

- threshold: YCbCr conversion + Cb histogram + Eq. 1 band (ours) vs
  ``cvtColor(BGR2YCrCb) + extractChannel + inRange`` (OpenCV, without the histogram we need).
- gauss: ``gauss5`` vs ``GaussianBlur(5x5, 0, REFLECT_101)``; filter + re-binarise vs blur + threshold.
- moravec: Eq. 4-5 vs ``cornerMinEigenVal(blockSize=5)`` (a same-cost stand-in) and vs a numpy
  transcription of Eq. 4-5.

Other modules join the table: ``benchmarks/atrv_stereo.py``, when present, is imported and its
``rows() -> list[tuple[name, ours_s, ref_s]]`` appended; its ``chain() -> float`` (stereo pairs per
second through the whole chain) is printed once.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from plugins.colour.threshold import ThresholdParams, threshold_image  # noqa: E402
from plugins.features.gauss import gauss5, gauss_filter_mask  # noqa: E402
from plugins.features.moravec import moravec  # noqa: E402

Row = tuple[str, float, float]
COLD: dict[str, float] = {}


def scene(seed: int = 0) -> np.ndarray:
    """320x240 BGR: grey floor and wall, a yellow box, a few coloured distractors, sensor noise."""
    rng = np.random.default_rng(seed)
    img = np.full((240, 320, 3), 120, np.uint8)
    img[140:] = (90, 100, 110)
    img[100:170, 130:200] = (40, 200, 220)
    img[60:90, 20:60] = (200, 60, 20)
    noise = rng.integers(-3, 4, img.shape)
    return np.clip(img.astype(np.int16) + noise, 0, 255).astype(np.uint8)


def median_time(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``fn()`` in seconds over ``repeats`` calls."""
    ts = np.empty(repeats)
    for k in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts[k] = time.perf_counter() - t0
    return float(np.median(ts))


def paired(fn: Callable[[], object], ref: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Median wall times (s) of ``fn()`` and ``ref()`` over ``repeats`` calls each, interleaved
    (fn, ref, fn, ref, ...): both see the same machine state, so their ratio is steadier on a shared
    host than two back-to-back series."""
    a, b = np.empty(repeats), np.empty(repeats)
    for k in range(repeats):
        t0 = time.perf_counter()
        fn()
        t1 = time.perf_counter()
        ref()
        a[k], b[k] = t1 - t0, time.perf_counter() - t1
    return float(np.median(a)), float(np.median(b))


def cold(name: str, fn: Callable[[], object]) -> None:
    t0 = time.perf_counter()
    fn()
    COLD[name] = time.perf_counter() - t0


def moravec_numpy(f: np.ndarray) -> np.ndarray:
    """Eq. 4-5 transcribed with numpy slicing (box sums by 25 shifted adds)."""
    f = f.astype(np.int32)
    h, w = f.shape
    out = np.zeros((h, w), np.int32)
    if h < 7 or w < 7:
        return out
    best = None
    for dy, dx in ((1, 0), (0, 1), (1, 1), (-1, 1)):
        d = np.zeros((h, w), np.int32)
        d[1:h - 1, 0:w - 1] = (f[1:h - 1, 0:w - 1] - f[1 + dy:h - 1 + dy, dx:w - 1 + dx]) ** 2
        s = np.zeros((h - 6, w - 6), np.int32)
        for a in range(-2, 3):
            for b in range(-2, 3):
                s += d[3 + a:h - 3 + a, 3 + b:w - 3 + b]
        best = s if best is None else np.minimum(best, s)
    out[3:h - 3, 3:w - 3] = best
    return out


def rows(repeats: int = 300) -> list[Row]:
    """This module's rows: (kernel, numba seconds, reference seconds)."""
    img = scene()
    p = ThresholdParams()
    cold("threshold ycbcr (yellow)", lambda: threshold_image(img, p))
    mask = threshold_image(img, p)
    cold("gauss", lambda: gauss_filter_mask(mask))
    filt = gauss_filter_mask(mask)
    cold("moravec", lambda: moravec(filt))

    def cv_threshold():
        ycc = cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)
        cb = cv2.extractChannel(ycc, 2)
        return cv2.inRange(cb, 41, 49)

    def cv_gauss_bin():
        b = cv2.GaussianBlur(np.where(mask == 100, 255, 0).astype(np.uint8), (5, 5), 0,
                             borderType=cv2.BORDER_REFLECT_101)
        return cv2.threshold(b, 127, 100, cv2.THRESH_BINARY)[1]

    out: list[Row] = []
    out.append(("ycbcr conv+hist+threshold vs cvtColor+extract+inRange",
                *paired(lambda: threshold_image(img, p), cv_threshold, repeats)))
    rnd = np.random.default_rng(1).integers(0, 256, img.shape, dtype=np.uint8)

    def cv_threshold_rnd():
        return cv2.inRange(cv2.extractChannel(cv2.cvtColor(rnd, cv2.COLOR_BGR2YCrCb), 2), 41, 49)

    # worst case of the yellow path: Cb below the neutral band in every 32-px chunk (all histogrammed)
    out.append(("ycbcr yellow, random image vs cvtColor+extract+inRange",
                *paired(lambda: threshold_image(rnd, p), cv_threshold_rnd, repeats)))
    out.append(("gauss5 blur vs GaussianBlur",
                *paired(lambda: gauss5(filt),
                        lambda: cv2.GaussianBlur(filt, (5, 5), 0, borderType=cv2.BORDER_REFLECT_101), repeats)))
    out.append(("gauss filter+rebinarise vs where+GaussianBlur+threshold",
                *paired(lambda: gauss_filter_mask(mask, 128, [100]), cv_gauss_bin, repeats)))
    out.append(("moravec Eq.4-5 vs cornerMinEigenVal(5)",
                *paired(lambda: moravec(filt), lambda: cv2.cornerMinEigenVal(filt, 5), repeats)))
    out.append(("moravec Eq.4-5 vs numpy transcription",
                median_time(lambda: moravec(filt), repeats), median_time(lambda: moravec_numpy(filt), max(repeats // 10, 5))))
    assert np.array_equal(moravec(filt), moravec_numpy(filt))
    return out


def _stereo_module():
    for name in ("benchmarks.atrv_stereo", "atrv_stereo"):
        try:
            return importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name not in (name, name.split(".")[0]):
                raise
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=300, help="warm calls per kernel (median)")
    ap.add_argument("--cv-threads", type=int, default=1,
                    help="OpenCV threads (default 1: the numba kernels are single-threaded; see the docstring)")
    args = ap.parse_args(argv)
    cv2.setNumThreads(args.cv_threads)
    print(f"OpenCV {cv2.__version__}, threads {cv2.getNumThreads()}; 320x240; median of {args.repeats}")
    table = rows(args.repeats)
    stereo = _stereo_module()
    if stereo is not None and hasattr(stereo, "rows"):
        table += list(stereo.rows())
    print("\ncold start (first call in this process: compile or cache load)")
    for name, t in COLD.items():
        print(f"  {name:<40s} {t * 1e3:9.2f} ms")
    width = max(len(r[0]) for r in table)
    print(f"\n{'kernel':<{width}s} | {'numba':>10s} | {'reference':>10s} | ratio")
    print(f"{'-' * width}-+-{'-' * 10}-+-{'-' * 10}-+------")
    for name, ours, ref in table:
        print(f"{name:<{width}s} | {ours * 1e6:7.1f} us | {ref * 1e6:7.1f} us | {ours / ref:5.2f}")
    if stereo is not None and hasattr(stereo, "chain"):
        print(f"\nwhole chain: {stereo.chain():.1f} stereo pairs/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
