"""Perception timing: detect_edges vs cv2.Canny, the node callback, eq. (12).

Targets: the whole node callback (decode, edges, pose, message construction) <= 5 ms per
frame at 320 x 240 and <= 20 ms at 640 x 480. Also reported: detect_edges against
cv2.Canny on the same frames, and the paper's eq. (12) k = time(20 x 20 template matching
over the frame) / time(detect_edges) (the paper estimates k = 7.3 from operation counts).
Runs single-threaded OpenCV so the figures do not depend on the machine's other load.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import cv2
import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from ispace_camera.render import RenderConfig, render_overhead
from ispace_common.conversions import array_to_image
from ispace_common.image_codec import encode_jpeg
from ispace_perception.edges import detect_edges, detect_edges_bgr
from ispace_perception.perception_node import PerceptionNode
from ispace_perception.templates import disc_template, match_template
from ispace_sim.world import load_world
from rclpy.context import Context
from rclpy.parameter import Parameter
from sensor_msgs.msg import CompressedImage
from std_msgs.msg import Header

SIZES = ((320, 240), (640, 480))
TARGET_MS = {320: 5.0, 640: 20.0}


def median_ms(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time [ms] of ``repeats`` calls of ``fn``, after one warm-up call."""
    fn()  # warm up (caches, first allocation)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def frame(width: int, height: int) -> np.ndarray:
    """A rendered frame of the default world with lighting effects, noise and one UGV."""
    world = load_world('default')
    cfg = RenderConfig(width_px=width, height_px=height, gain=1.1, gradient=0.3,
                       noise_std=3.0)
    return render_overhead(world, {'ugv0': (1.0, 1.0, 0.5)}, config=cfg)


def bench_size(width: int, height: int, *,
               context: Context) -> tuple[str, list[str], str, bool]:
    """(edges row, node rows, eq. 12 row, node targets met) for one frame size."""
    img = frame(width, height)
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    reps = 100 if width == 320 else 40
    t_bgr = median_ms(lambda: detect_edges_bgr(img), reps)
    t_gray = median_ms(lambda: detect_edges(gray), reps)
    t_canny = median_ms(lambda: cv2.Canny(gray, 50, 150), reps)
    row_edges = (f'| {width} x {height} | {t_bgr:.2f} | {t_gray:.2f} | {t_canny:.2f} | '
                 f'{t_bgr / t_canny:.1f} | {t_gray / t_canny:.1f} |')
    tmpl = disc_template(20)
    grayf = gray.astype(np.float32)
    t_tm = median_ms(lambda: match_template(gray, tmpl), reps)
    t_tm_direct = median_ms(lambda: cv2.filter2D(grayf, -1, tmpl), reps)
    row_k = (f'| {width} x {height} | {t_tm:.2f} | {t_tm_direct:.2f} | {t_gray:.2f} | '
             f'{t_tm / t_gray:.2f} | {t_tm / t_bgr:.2f} |')
    rows_node, ok = [], True
    header = Header(frame_id='camera', stamp=Time(sec=1))
    for transport in ('raw', 'compressed'):
        node = PerceptionNode(context=context, parameter_overrides=[
            Parameter('transport', value=transport),
            Parameter('workspace_width', value=4.0),
            Parameter('stats_period', value=0.0)])
        if transport == 'raw':
            msg = array_to_image(img, 'bgr8', header=header)
            t_node = median_ms(lambda m=msg, n=node: n.on_image(m), reps)
        else:
            cmsg = CompressedImage(header=header, format='jpeg', data=encode_jpeg(img, 50))
            t_node = median_ms(lambda m=cmsg, n=node: n.on_compressed(m), reps)
        if node.frames_processed < reps or node.pose_missing:
            print(f'warning: {transport} {width}: processed {node.frames_processed}, '
                  f'pose missing {node.pose_missing}')
        met = t_node <= TARGET_MS[width]
        ok &= met
        rows_node.append(f'| {width} x {height} | {transport} | {t_node:.2f} | '
                         f'<= {TARGET_MS[width]:.0f} | {"met" if met else "NOT met"} |')
        node.destroy_node()
    return row_edges, rows_node, row_k, ok


def main() -> int:
    """Print the perception tables; the exit status."""
    cv2.setNumThreads(1)
    rows_edges, rows_node, rows_k = [], [], []
    context = Context()
    rclpy.init(context=context)
    ok = True
    try:
        for width, height in SIZES:
            row_edges, node_rows, row_k, met = bench_size(width, height, context=context)
            rows_edges.append(row_edges)
            rows_node.extend(node_rows)
            rows_k.append(row_k)
            ok &= met
    finally:
        rclpy.shutdown(context=context)

    print('### Perception: detect_edges vs cv2.Canny (median ms, one thread)\n')
    print('| frame | detect_edges BGR (max of 3 channels) | detect_edges grey | cv2.Canny grey '
          '| ratio BGR / Canny | ratio grey / Canny |')
    print('|---|---|---|---|---|---|')
    print('\n'.join(rows_edges))
    print('\n### Perception: node callback per frame (decode, edges, pose, messages)\n')
    print('| frame | transport | median ms | target ms | target |')
    print('|---|---|---|---|---|')
    print('\n'.join(rows_node))
    print('\n### Perception: eq. (12), 20 x 20 template matching vs detect_edges (same frame)\n')
    print('| frame | matchTemplate 20x20 ms | filter2D 20x20 ms | detect_edges grey ms | '
          'k = TM / edges grey | k = TM / edges BGR |')
    print('|---|---|---|---|---|---|')
    print('\n'.join(rows_k))
    print('\nThe paper estimates k = 7.3 from operation counts of direct convolution; OpenCV '
          'computes 20 x 20 correlations by DFT and the separable 7-tap filters in O(7) per '
          'pixel, so the measured k is of a different pair of implementations.')
    print(f'\nnode callback targets: {"all met" if ok else "NOT all met"}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
