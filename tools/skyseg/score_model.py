#!/usr/bin/python3
"""Scores an exported sky model (ONNX, through OpenCV dnn: what canyon runs) on the real pairs and
on canyon-sim renders, with train_skyseg.py's pipeline and IoU, next to Otsu-blue.

  /usr/bin/python3 tools/skyseg/score_model.py --model config/models/skyseg_unet.onnx \\
      [--real-dir DIR] [--sim-dir RUN ...]

Real-pair scores of a model trained on those pairs are in-sample; the held-out numbers come from
train_skyseg.py --folds 3.
"""

import argparse
import os
import sys

import cv2
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import train_skyseg as T  # noqa: E402


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--real-dir", default=os.path.join(here, "../../../shared/data/fisheye_sky_masks"))
    ap.add_argument("--sim-dir", nargs="*", default=[])
    args = ap.parse_args()
    cv2.setNumThreads(1)
    net = cv2.dnn.readNetFromONNX(args.model)

    class Fwd:  # predict_logits' net(x) through OpenCV
        def __call__(self, x):
            net.setInput(x.numpy())
            return T.torch.from_numpy(net.forward())

    fwd = Fwd()
    real = T.load_real(args.real_dir)
    if real:
        s = T.score(fwd, real, args.size)
        o = {k: T.iou(T.otsu_blue(rgb) > 0, gt > 127) for k, rgb, gt in real}
        print("real  " + " ".join(f"{k} {s[k]:.3f} (otsu {o[k]:.3f})" for k in s) +
              f"  mean {np.mean(list(s.values())):.4f} (otsu {np.mean(list(o.values())):.4f})")
    for d in args.sim_dir:
        pairs = T.load_sim([d], args.size)
        r = T.score_sim(fwd, pairs, args.size)
        ro = {"per": []}
        for _, rgb, gt in pairs:
            ro["per"].append(T.iou(T.otsu_blue(rgb) > 0, gt > 127))
        print(f"sim {d}: {r['frames']} frames, IoU mean {r['mean']:.4f} min {r['min']:.4f} "
              f"pooled {r['pooled']:.4f} (otsu mean {np.mean(ro['per']):.4f})")


if __name__ == "__main__":
    main()
