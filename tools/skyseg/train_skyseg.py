#!/usr/bin/python3
"""Trains canyon's sky segmenter (a small U-net), exports it to ONNX for OpenCV 4.6 dnn.

Training data: domain-randomized fisheye renders (synth_sky.py) and, unless --no-real, the real
pairs of ../shared/data/fisheye_sky_masks except those in --holdout (rotations, flips, colour
jitter, blur, noise, JPEG). The real images are never copied anywhere: they are read from
--real-dir at training time only.

Deployed contract (core/vision/cv/unet_sky_segmenter.cc does exactly this):
  input   RGB, resized to SIZE x SIZE with cv::INTER_AREA, x' = (x - 127.5) / 63.75, NCHW float
  output  1 x 1 x SIZE x SIZE sky logit; resized to the image with cv::INTER_LINEAR; sky = logit > 0
          inside the circle inscribed in the image

Shipped model (config/models/skyseg_unet.onnx), reproduced by (tools/skyseg/README.md)
  tools/skyseg/render_sim_sets.sh build/bin/canyon /tmp/skyseg_sim
  S=/tmp/skyseg_sim
  nice -n 10 /usr/bin/python3 tools/skyseg/train_skyseg.py --out config/models/skyseg_unet \
      --synth-cache $S/synth600.npz --sim-dir $S/canyon1_s2 $S/canyon1_s3 $S/canyon1_s4 \
      $S/canyon1_s5 $S/tst_s1 $S/tst_s2 --sim-eval-dir $S/canyon2_s7
Held-out scores, 3-fold cross-validation (the model scoring image k never saw image k; same
recipe and seeds as the shipped model, 4 real pairs for training instead of 6): the same command
with --folds 3 --out /tmp/skyseg_cv/cv
  (or one process per fold: add --only-fold 0, 1, 2; the folds are independent and identical)
"""

import argparse
import glob
import json
import os
import sys
import time

import cv2
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import synth_sky  # noqa: E402

MEAN = 127.5
SCALE = 1.0 / 63.75


class Block(nn.Sequential):
    """n x (3x3 conv, batch norm, ReLU); batch norm folds into the conv at export."""

    def __init__(self, cin, cout, n=2):
        layers = []
        for k in range(n):
            layers += [nn.Conv2d(cin if k == 0 else cout, cout, 3, padding=1, bias=False),
                       nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]
        super().__init__(*layers)


class UNet(nn.Module):
    """U-net of depth len(ch) - 1; ConvTranspose(2, stride 2) up-sampling (OpenCV 4.6 imports
    it). The full-resolution level has one conv per side instead of two: it costs most per
    channel. The shipped (4, 8, 16, 32, 48) with one decoder conv per level costs 11 ms CPU per
    256 x 256 frame in OpenCV dnn (the previous (6, 12, 24, 32) with two: 17.7 ms)."""

    def __init__(self, ch=(4, 8, 16, 32, 48), dec_convs=1, cin=4):
        super().__init__()
        depth = [1] + [dec_convs] * (len(ch) - 1)
        self.enc = nn.ModuleList([Block(cin, ch[0], 1)] + [Block(ch[i], ch[i + 1]) for i in range(len(ch) - 1)])
        self.up = nn.ModuleList([nn.ConvTranspose2d(ch[i + 1], ch[i], 2, stride=2)
                                 for i in reversed(range(len(ch) - 1))])
        self.dec = nn.ModuleList([Block(2 * ch[i], ch[i], depth[i]) for i in reversed(range(len(ch) - 1))])
        self.head = nn.Conv2d(ch[0], 1, 1)

    def forward(self, x):
        skips = []
        for i, e in enumerate(self.enc):
            x = e(x)
            if i < len(self.enc) - 1:
                skips.append(x)
                x = F.max_pool2d(x, 2)
        for up, dec in zip(self.up, self.dec):
            x = dec(torch.cat([up(x), skips.pop()], 1))
        return self.head(x)


def otsu_threshold(hist):
    """Otsu's threshold of a 256-bin histogram, the arithmetic of core/vision/sky_segmenter.cc
    (same order of double operations, so the same t on ties)."""
    total = float(sum(int(h) for h in hist))
    sum_all = float(sum(v * int(h) for v, h in enumerate(hist)))
    if total == 0.0:
        return 0
    w0 = sum0 = 0.0
    best, best_t = -1.0, 0
    for t in range(256):
        w0 += float(int(hist[t]))
        sum0 += t * float(int(hist[t]))
        w1 = total - w0
        if w0 == 0.0:
            continue
        if w1 == 0.0:
            break
        m0 = sum0 / w0
        m1 = (sum_all - sum0) / w1
        between = w0 * w1 * (m0 - m1) * (m0 - m1)
        if between > best:
            best, best_t = between, t
    if best < 0.0:
        return int(sum_all / total)
    return best_t


_circles = {}


def lens_circle(h, w):
    """The circle inscribed in the image (FisheyeCircle::inscribed): outside is never sky."""
    if (h, w) not in _circles:
        yy, xx = np.mgrid[:h, :w]
        _circles[(h, w)] = (xx - (w - 1) / 2) ** 2 + (yy - (h - 1) / 2) ** 2 <= (min(h, w) / 2) ** 2
    return _circles[(h, w)]


def otsu_blue(rgb_u8):
    """OtsuSkySegmenter on an RGB image: 255 where blue > Otsu's threshold inside the circle."""
    circ = lens_circle(*rgb_u8.shape[:2])
    b = rgb_u8[:, :, 2]
    t = otsu_threshold(np.bincount(b[circ], minlength=256))
    return np.where(circ & (b > t), 255, 0).astype(np.uint8)


OTSU_CHANNEL = True  # the net's 4th input plane: the Otsu-blue mask of the net-size image


def normalize(rgb_u8):
    """HWC uint8 RGB (net size) -> CHW float32, the deployed normalization: R, G, B and, with
    OTSU_CHANNEL, the Otsu-blue mask of the same image, each (x - 127.5) / 63.75."""
    x = rgb_u8
    if OTSU_CHANNEL:
        x = np.concatenate([rgb_u8, otsu_blue(rgb_u8)[..., None]], axis=2)
    return ((x.astype(np.float32) - MEAN) * SCALE).transpose(2, 0, 1)


def load_real(real_dir):
    pairs = []
    for f in sorted(glob.glob(os.path.join(real_dir, "*_img_roi.jpg"))):
        img = cv2.imread(f, cv2.IMREAD_COLOR)
        gt = cv2.imread(f[:-4] + ".png", cv2.IMREAD_GRAYSCALE)
        if img is None or gt is None:
            continue
        pairs.append((os.path.basename(f)[:6], img[:, :, ::-1].copy(), gt))
    return pairs


def load_sim(dirs, size):
    """`canyon sim --fisheye` renders (tools/skyseg/render_sim_sets.sh): every img_*.png with its
    true mask_*.png in DIR/fisheye (or DIR), RGB uint8 and a float mask, at size x size."""
    pairs = []
    for d in dirs:
        sub = os.path.join(d, "fisheye") if os.path.isdir(os.path.join(d, "fisheye")) else d
        files = sorted(glob.glob(os.path.join(sub, "img_*.png")))
        if not files:
            raise SystemExit(f"train_skyseg: no img_*.png in {sub}")
        for f in files:
            img = cv2.imread(f, cv2.IMREAD_COLOR)
            gt = cv2.imread(os.path.join(sub, "mask_" + os.path.basename(f)[4:]), cv2.IMREAD_GRAYSCALE)
            if img is None or gt is None:
                raise SystemExit(f"train_skyseg: cannot read {f} or its mask")
            if img.shape[:2] != (size, size):
                img = cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA)
                gt = cv2.resize(gt, (size, size), interpolation=cv2.INTER_AREA)
            pairs.append((os.path.relpath(f, d), img[:, :, ::-1].copy(), gt))
    return pairs


def synth_set(args, log):
    """synth_sky.py's renders (seeds args.seed + 1000 + i), cached in --synth-cache when given
    (they take about 0.8 s each; the cache holds exactly what the loop would render)."""
    key = f"n{args.n_synth}_s{args.size}_seed{args.seed}"
    if args.synth_cache and os.path.exists(args.synth_cache):
        z = np.load(args.synth_cache)
        if str(z["key"]) == key:
            log(f"  {args.n_synth} synthetic renders from {args.synth_cache}")
            return list(zip(z["im"], z["m"]))
    t0 = time.time()
    synth = [synth_sky.render(np.random.default_rng(args.seed + 1000 + i), args.size) for i in range(args.n_synth)]
    log(f"  {len(synth)} synthetic renders in {time.time() - t0:.0f} s")
    if args.synth_cache:
        np.savez(args.synth_cache, key=key, im=np.stack([a for a, _ in synth]), m=np.stack([b for _, b in synth]))
    return synth


def augment_real(rng, rgb, gt, size):
    """Rotation about the centre (white surround as in the data), flip, scale, colour. The pair is
    first reduced to 2 x size (cv::INTER_AREA): rotating the full 926 x 926 frame cost most of a
    training step's time."""
    if gt.shape[0] > 2 * size:
        rgb = cv2.resize(rgb, (2 * size, 2 * size), interpolation=cv2.INTER_AREA)
        gt = cv2.resize(gt, (2 * size, 2 * size), interpolation=cv2.INTER_AREA)
    h, w = gt.shape
    ang = rng.uniform(0, 360)
    sc = rng.uniform(0.9, 1.1)
    M = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), ang, sc)
    im = cv2.warpAffine(rgb, M, (w, h), flags=cv2.INTER_LINEAR, borderValue=(255, 255, 255))
    m = cv2.warpAffine(gt, M, (w, h), flags=cv2.INTER_LINEAR, borderValue=0)
    if rng.random() < 0.5:
        im, m = im[:, ::-1], m[:, ::-1]
    im = cv2.resize(np.ascontiguousarray(im), (size, size), interpolation=cv2.INTER_AREA)
    m = cv2.resize(np.ascontiguousarray(m), (size, size), interpolation=cv2.INTER_AREA).astype(np.float32) / 255
    return colour_jitter(rng, im), m


def colour_jitter(rng, im):
    x = im.astype(np.float32) / 255
    x = x * rng.uniform(0.75, 1.3) * rng.uniform(0.9, 1.1, 3).astype(np.float32)
    grey = x.mean(2, keepdims=True)
    x = grey + (x - grey) * rng.uniform(0.6, 1.4)
    x = np.clip(x, 0, 1) ** rng.uniform(0.75, 1.3)
    if rng.random() < 0.3:
        x = cv2.GaussianBlur(x, (0, 0), rng.uniform(0.3, 1.2))
    x = x + rng.standard_normal(x.shape, dtype=np.float32) * np.float32(rng.uniform(0, 0.02))
    out = np.clip(x * 255 + 0.5, 0, 255).astype(np.uint8)
    if rng.random() < 0.3:
        enc = cv2.imencode(".jpg", out[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(50, 95))])[1]
        out = cv2.imdecode(enc, cv2.IMREAD_COLOR)[:, :, ::-1]
    return np.ascontiguousarray(out)


def predict_logits(net, rgb, size):
    """Full-resolution logit map of one RGB image, through the deployed pipeline."""
    h, w = rgb.shape[:2]
    x = cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA)
    with torch.no_grad():
        y = net(torch.from_numpy(normalize(x))[None])[0, 0].numpy()
    return cv2.resize(y, (w, h), interpolation=cv2.INTER_LINEAR)


def iou(pred, gt):
    u = np.logical_or(pred, gt).sum()
    return float(np.logical_and(pred, gt).sum() / u) if u else 1.0


def train(args, synth, real_train, seed, log, sim=()):
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    size, crop = args.size, args.crop
    log(f"  real pairs for training: {[k for k, _, _ in real_train]}")
    net = UNet(tuple(args.channels), args.dec_convs, 4 if OTSU_CHANNEL else 3)
    opt = torch.optim.AdamW(net.parameters(), lr=args.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=args.iters)
    net.train()
    t0 = time.time()
    for it in range(args.iters):
        xs, ys = [], []
        for _ in range(args.batch):
            if real_train and rng.random() < args.real_frac:
                _, rgb, gt = real_train[rng.integers(len(real_train))]
                im, m = augment_real(rng, rgb, gt, size)
            else:
                if sim and rng.random() < args.sim_frac:
                    _, im, m8 = sim[rng.integers(len(sim))]
                    m = m8.astype(np.float32) / 255
                else:
                    im, m = synth[rng.integers(len(synth))]
                if rng.random() < 0.5:
                    im, m = im[:, ::-1], m[:, ::-1]
                k = int(rng.integers(4))
                im, m = np.rot90(im, k), np.rot90(m, k)
                im = colour_jitter(rng, np.ascontiguousarray(im))
            y0, x0 = rng.integers(0, size - crop + 1, 2)
            # normalized before cropping: the Otsu plane is the whole image's, as deployed
            xs.append(np.ascontiguousarray(normalize(np.ascontiguousarray(im))[:, y0:y0 + crop, x0:x0 + crop]))
            ys.append(np.ascontiguousarray(m[y0:y0 + crop, x0:x0 + crop])[None])
        x = torch.from_numpy(np.stack(xs))
        y = torch.from_numpy(np.stack(ys).astype(np.float32))
        logit = net(x)
        p = torch.sigmoid(logit)
        dice = 1 - (2 * (p * y).sum() + 1) / (p.sum() + y.sum() + 1)
        loss = F.binary_cross_entropy_with_logits(logit, y) + 0.5 * dice
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if it % 100 == 0 or it == args.iters - 1:
            log(f"  iter {it:5d} loss {loss.item():.4f} ({time.time() - t0:.0f} s)")
    net.eval()
    return net


def inline_identities(model):
    """torch 1.13 exports a shared weight as Identity(initializer); OpenCV 4.6 rejects Identity:
    give each consumer the initializer itself and drop the Identity nodes."""
    import onnx

    g = model.graph
    inits = {i.name: i for i in g.initializer}
    rename = {}
    keep = []
    for node in g.node:
        if node.op_type == "Identity" and node.input[0] in inits:
            rename[node.output[0]] = node.input[0]
        else:
            keep.append(node)
    for node in keep:
        for k, name in enumerate(node.input):
            if name in rename:
                node.input[k] = rename[name]
    for o in g.output:
        if o.name in rename:
            raise RuntimeError("graph output is an Identity of a weight")
    del g.node[:]
    g.node.extend(keep)
    onnx.checker.check_model(model)
    return model, len(rename)


def export(net, size, out_prefix, log):
    import onnx

    path = out_prefix + ".onnx"
    dummy = torch.zeros(1, 4 if OTSU_CHANNEL else 3, size, size)
    torch.onnx.export(net, dummy, path, opset_version=11, input_names=["image"],
                      output_names=["sky_logit"], do_constant_folding=True)
    model, n = inline_identities(onnx.load(path))
    onnx.save(model, path)
    ops = sorted({n.op_type for n in model.graph.node})
    log(f"  exported {path} ({os.path.getsize(path)} B), {n} Identity node(s) inlined, ops {ops}")
    # Stored reference for the C++ test: a fixed input (a deterministic synthetic render, as a
    # lossless PNG; the test normalizes it with the segmenter's own code) and torch's output for
    # it, raw little-endian float32 1 x 1 x SIZE x SIZE.
    ref_rgb = synth_sky.render(np.random.default_rng(12345), size)[0]
    cv2.imwrite(out_prefix + "_ref_input.png", ref_rgb[:, :, ::-1])
    ref = np.ascontiguousarray(normalize(ref_rgb)[None])
    with torch.no_grad():
        out = net(torch.from_numpy(ref)).numpy()
    out.astype("<f4").tofile(out_prefix + "_ref_output.f32")
    cvnet = cv2.dnn.readNetFromONNX(path)
    cvnet.setInput(ref)
    diff = float(np.abs(cvnet.forward() - out).max())
    log(f"  OpenCV {cv2.__version__} dnn vs torch on the stored input: max |diff| {diff:.2e}")
    return diff


def score_sim(net, pairs, size):
    """IoU of the sky class on simulator renders (true masks): per-frame mean and min, and pooled
    over every frame (sum of intersections / sum of unions)."""
    per, inter, union = [], 0, 0
    for _, rgb, gt in pairs:
        p = (predict_logits(net, rgb, size) > 0) & lens_circle(*gt.shape)
        g = gt > 127
        i, u = int(np.logical_and(p, g).sum()), int(np.logical_or(p, g).sum())
        inter, union = inter + i, union + u
        per.append(i / u if u else 1.0)
    return {"frames": len(per), "mean": float(np.mean(per)), "min": float(np.min(per)),
            "pooled": inter / union if union else 1.0}


def score(net, pairs, size):
    res = {}
    for key, rgb, gt in pairs:
        res[key] = iou((predict_logits(net, rgb, size) > 0) & lens_circle(*gt.shape), gt > 127)
    return res


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    here = os.path.dirname(os.path.abspath(__file__))
    ap.add_argument("--real-dir", default=os.path.join(here, "../../../shared/data/fisheye_sky_masks"))
    ap.add_argument("--no-real", action="store_true", help="train on synthetic renders only")
    ap.add_argument("--folds", type=int, default=0,
                    help="k-fold cross-validation over the real pairs (no export); 0: train the shipped model")
    ap.add_argument("--only-fold", type=int, default=-1,
                    help="with --folds: run only this fold (folds in parallel processes)")
    ap.add_argument("--out", required=True, help="output prefix (.onnx, _ref_input.png, _ref_output.f32, .json, .log)")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--crop", type=int, default=128)
    ap.add_argument("--channels", type=int, nargs="+", default=[4, 8, 16, 32, 48],
                    help="channels per level (the previous model: 6 12 24 32 with --dec-convs 2)")
    ap.add_argument("--dec-convs", type=int, default=1, help="3x3 convs per decoder level below the top")
    ap.add_argument("--iters", type=int, default=1500)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--lr", type=float, default=5e-3)
    ap.add_argument("--n-synth", type=int, default=600)
    ap.add_argument("--real-frac", type=float, default=0.5)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-otsu-channel", action="store_true",
                    help="RGB input only (no Otsu-blue mask plane)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--sim-dir", nargs="+", default=[],
                    help="canyon sim --fisheye run folders to train on (tools/skyseg/render_sim_sets.sh)")
    ap.add_argument("--sim-frac", type=float, default=0.5,
                    help="share of the non-real samples drawn from --sim-dir (the rest: synth_sky.py)")
    ap.add_argument("--sim-eval-dir", nargs="+", default=[],
                    help="held-out canyon sim --fisheye run folders, scored and never trained on")
    ap.add_argument("--synth-cache", default="", help="npz file caching synth_sky.py's renders")
    args = ap.parse_args()
    assert args.size % 2 ** (len(args.channels) - 1) == 0 and args.crop % 2 ** (len(args.channels) - 1) == 0
    global OTSU_CHANNEL
    OTSU_CHANNEL = not args.no_otsu_channel
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    logf = open(args.out + ".log", "w")

    def log(msg):
        print(msg, flush=True)
        logf.write(msg + "\n")
        logf.flush()

    log(f"train_skyseg: {' '.join(sys.argv[1:])} (torch {torch.__version__})")
    real = load_real(args.real_dir)
    log(f"  {len(real)} real pairs in {args.real_dir}")
    t0 = time.time()
    synth = synth_set(args, log)
    sim = load_sim(args.sim_dir, args.size)
    sim_eval = load_sim(args.sim_eval_dir, args.size)
    log(f"  {len(sim)} canyon-sim renders for training from {args.sim_dir}")
    log(f"  {len(sim_eval)} held-out canyon-sim renders from {args.sim_eval_dir}")
    summary = {"args": vars(args)}

    def log_sim(net, tag):
        if not sim_eval:
            return None
        r = score_sim(net, sim_eval, args.size)
        log(f"  {tag} held-out sim IoU over {r['frames']} frames: mean {r['mean']:.4f} "
            f"min {r['min']:.4f} pooled {r['pooled']:.4f}")
        return r
    if args.folds:
        keys = [k for k, _, _ in real]
        held = {}
        for f in range(args.folds) if args.only_fold < 0 else [args.only_fold]:
            test = [p for i, p in enumerate(real) if i % args.folds == f]
            tr = [] if args.no_real else [p for i, p in enumerate(real) if i % args.folds != f]
            log(f"fold {f}: held out {[k for k, _, _ in test]}")
            net = train(args, synth, tr, args.seed + f, log, sim)
            torch.save(net.state_dict(), f"{args.out}_fold{f}.pt")
            summary[f"sim_iou_fold{f}"] = log_sim(net, f"fold {f}")
            for k, v in score(net, test, args.size).items():
                held[k] = v
                log(f"  held-out IoU {k}: {v:.4f}")
        summary["held_out_iou"] = held
        log("held-out IoU: " + " ".join(f"{k} {held[k]:.3f}" for k in keys if k in held) +
            f"  mean {np.mean(list(held.values())):.4f} min {min(held.values()):.4f}")
    else:
        net = train(args, synth, [] if args.no_real else real, args.seed, log, sim)
        summary["opencv_vs_torch_max_abs_diff"] = export(net, args.size, args.out, log)
        summary["sim_iou"] = log_sim(net, "shipped model")
        s = score(net, real, args.size)
        summary["iou_real"] = s
        log("IoU on the real pairs" + (" (not seen in training)" if args.no_real else " (trained on them)") +
            ": " + " ".join(f"{k} {v:.3f}" for k, v in s.items()) + f"  mean {np.mean(list(s.values())):.4f}")
    summary["train_seconds"] = time.time() - t0
    log(f"  total {summary['train_seconds']:.0f} s")
    with open(args.out + ".json", "w") as f:
        json.dump(summary, f, indent=1)


if __name__ == "__main__":
    main()
