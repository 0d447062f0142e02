"""Domain-randomized upward fisheye sky images with their true sky masks (numpy + OpenCV only).

An equidistant 180 deg camera looks at the zenith from a street: the walls of the street are
drawn where they are in the fisheye (top edge at elevation atan(h |sin(az - street)| / d)), with
window grids in wall coordinates (some windows reflect the sky), and trees are noisy foliage
blobs with gaps that show the sky. Sky: gradient, clouds, sun glare. Camera: circle of random
radius on a white or black surround, dark lens rim, vignetting, exposure, colour cast, blur,
noise and JPEG. Everything follows from one numpy Generator, so a seed gives the same images.
"""

import cv2
import numpy as np


def _noise(rng, size, scales=(4, 8, 16, 32), weights=None):
    """Fractal value noise in [0, 1], size x size."""
    acc = np.zeros((size, size), np.float32)
    weights = weights or [1.0 / (i + 1) for i in range(len(scales))]
    for s, w in zip(scales, weights):
        g = rng.random((s, s)).astype(np.float32)
        acc += w * cv2.resize(g, (size, size), interpolation=cv2.INTER_CUBIC)
    acc -= acc.min()
    return acc / max(acc.max(), 1e-6)


def _hsv_colour(h_deg, s, v):
    px = np.uint8([[[int(h_deg / 2) % 180, int(255 * s), int(255 * v)]]])
    return cv2.cvtColor(px, cv2.COLOR_HSV2RGB)[0, 0].astype(np.float32) / 255.0


def _sky(rng, n, el, az):
    """Sky radiance (n x n x 3, RGB in [0, 1]) as a function of elevation and azimuth."""
    zen = _hsv_colour(rng.uniform(195, 225), rng.uniform(0.25, 0.75), rng.uniform(0.6, 0.95))
    hor = _hsv_colour(rng.uniform(190, 230), rng.uniform(0.0, 0.25), rng.uniform(0.8, 1.0))
    if rng.random() < 0.15:  # overcast: grey sky
        zen = np.full(3, rng.uniform(0.55, 0.9), np.float32)
        hor = np.clip(zen + rng.uniform(0.0, 0.15), 0, 1) * np.ones(3, np.float32)
    t = np.clip(el / (np.pi / 2), 0, 1)[..., None] ** rng.uniform(0.5, 1.5)
    sky = hor * (1 - t) + zen * t
    cover = rng.uniform(0.0, 0.9)
    cl = _noise(rng, n, (3, 6, 12, 24, 48))
    alpha = np.clip((cl - (1 - cover)) * rng.uniform(2, 6), 0, 1)[..., None]
    shade = _noise(rng, n, (4, 8, 16))[..., None]
    cloud = rng.uniform(0.75, 1.0) - rng.uniform(0.0, 0.35) * shade
    sky = sky * (1 - alpha) + cloud * alpha
    return sky.astype(np.float32)


def _sun(rng, n, el, az):
    """Sun position (elevation, azimuth) and its glare (n x n, >= 0) added to everything."""
    s_el, s_az = rng.uniform(0.3, 1.5), rng.uniform(-np.pi, np.pi)
    cosang = np.sin(el) * np.sin(s_el) + np.cos(el) * np.cos(s_el) * np.cos(az - s_az)
    ang = np.arccos(np.clip(cosang, -1, 1))
    glare = rng.uniform(0.2, 1.2) * np.exp(-ang / rng.uniform(0.05, 0.3))
    return glare.astype(np.float32) if rng.random() < 0.7 else np.zeros_like(el)


def _walls(rng, n, el, az, sky, img, mask):
    """Street walls: one or two sides, piecewise heights, window grids, glass reflecting sky."""
    street = rng.uniform(-np.pi, np.pi)
    rel = az - street
    s = np.sin(rel)
    c = np.cos(rel)
    sides = [1, -1] if rng.random() < 0.75 else [int(rng.choice([1, -1]))]
    for side in sides:
        d = rng.uniform(8, 30)  # distance to the wall [m]
        on_side = side * s > 1e-3
        x = d * c / np.maximum(np.abs(s), 1e-3)  # along the street [m]
        # piecewise building heights along the street
        n_b = rng.integers(1, 6)
        edges = np.sort(rng.uniform(-80, 80, n_b - 1)) if n_b > 1 else np.array([])
        heights = d * rng.uniform(0.3, 3.0, n_b)
        if rng.random() < 0.3:
            heights[rng.integers(0, n_b)] = rng.uniform(0, 4)  # a gap in the row
        h_at = heights[np.searchsorted(edges, x)]
        z = d * np.tan(np.minimum(el, 1.55)) / np.maximum(np.abs(s), 1e-3)  # height on the wall
        solid = on_side & (z < h_at)
        if not solid.any():
            continue
        base = _hsv_colour(rng.uniform(0, 60), rng.uniform(0.0, 0.45), rng.uniform(0.3, 0.95))
        per_b = rng.uniform(0.75, 1.15, n_b)[np.searchsorted(edges, x)][..., None]
        wx, wz = rng.uniform(1.2, 4.0), rng.uniform(2.8, 3.8)
        fx, fz = rng.uniform(0.3, 0.8), rng.uniform(0.3, 0.75)
        win = ((x / wx) % 1 < fx) & ((z / wz) % 1 < fz)
        glass_all = rng.random() < 0.25  # curtain-wall tower: the whole facade reflects
        tex = base * per_b * (0.85 + 0.3 * _noise(rng, n, (16, 64, 128))[..., None])
        refl = rng.uniform(0.3, 0.9)
        win_col = _hsv_colour(rng.uniform(180, 240), rng.uniform(0, 0.4), rng.uniform(0.05, 0.5))
        # glass mirrors the sky from a slightly different direction
        mirrored = np.flip(sky, axis=int(rng.integers(0, 2)))
        glass = refl * mirrored + (1 - refl) * win_col
        if glass_all:
            facade = glass * rng.uniform(0.6, 1.0)
            mull = (((x / wx) % 1) < 0.06) | (((z / wz) % 1) < 0.06)
            facade = np.where(mull[..., None], tex, facade)
        else:
            facade = np.where(win[..., None], glass if rng.random() < 0.6 else win_col, tex)
        # shade towards the ground (walls are darker low down)
        facade = facade * (0.6 + 0.4 * np.clip(z / max(h_at.max(), 1), 0, 1))[..., None]
        img[solid] = facade[solid]
        mask[solid] = 0


def _trees(rng, n, r, phi, R, img, mask):
    """Foliage blobs near the rim: noisy density with gaps, branches, various greens."""
    for _ in range(rng.integers(0, 6)):
        ca = rng.uniform(-np.pi, np.pi)
        cr = rng.uniform(0.45, 1.05) * R
        cx, cy = n / 2 + cr * np.cos(ca), n / 2 + cr * np.sin(ca)
        rad = rng.uniform(0.2, 0.8) * R
        yy, xx = np.mgrid[:n, :n].astype(np.float32)
        dist = np.hypot(xx - cx, yy - cy) / rad
        dens = _noise(rng, n, (8, 16, 32, 64, 128), [0.6, 0.6, 0.7, 0.8, 0.6])
        thr = rng.uniform(0.35, 0.6)
        leaf = (dens * np.clip(1.3 - dist, 0, 1.3)) > thr * 0.75
        if not leaf.any():
            continue
        g = _hsv_colour(rng.uniform(60, 140), rng.uniform(0.25, 0.8), rng.uniform(0.1, 0.6))
        lum = 0.5 + _noise(rng, n, (32, 96, 192))[..., None]
        col = np.clip(g * lum, 0, 1)
        img[leaf] = col[leaf]
        mask[leaf] = 0
        # branches: dark lines from the trunk side towards the blob
        for _ in range(rng.integers(0, 6)):
            a0 = ca + rng.uniform(-0.4, 0.4)
            p0 = (int(n / 2 + R * 1.05 * np.cos(a0)), int(n / 2 + R * 1.05 * np.sin(a0)))
            p1 = (int(cx + rng.normal(0, rad / 2)), int(cy + rng.normal(0, rad / 2)))
            m8 = np.zeros((n, n), np.uint8)
            cv2.line(m8, p0, p1, 255, int(rng.integers(1, max(2, n // 80))), cv2.LINE_AA)
            b = m8 > 127
            img[b] = rng.uniform(0.05, 0.3)
            mask[b] = 0


def _poles(rng, n, R, img, mask):
    """Lamp posts and cables: thin dark lines (non-sky)."""
    for _ in range(rng.integers(0, 3)):
        a = rng.uniform(-np.pi, np.pi)
        p0 = (int(n / 2 + R * np.cos(a)), int(n / 2 + R * np.sin(a)))
        length = rng.uniform(0.2, 0.8) * R
        p1 = (int(p0[0] - length * np.cos(a)), int(p0[1] - length * np.sin(a)))
        m8 = np.zeros((n, n), np.uint8)
        cv2.line(m8, p0, p1, 255, int(rng.integers(max(1, n // 200), max(2, n // 60))), cv2.LINE_AA)
        if rng.random() < 0.5:  # lamp head
            cv2.ellipse(m8, p1, (int(n // 40), int(n // 90)), float(np.degrees(a)), 0, 360, 255, -1)
        b = m8 > 127
        img[b] = rng.uniform(0.05, 0.5)
        mask[b] = 0
    for _ in range(rng.integers(0, 3)):  # cables across the sky
        a, b_ = rng.uniform(-np.pi, np.pi, 2)
        p0 = (int(n / 2 + R * np.cos(a)), int(n / 2 + R * np.sin(a)))
        p1 = (int(n / 2 + R * np.cos(b_)), int(n / 2 + R * np.sin(b_)))
        m8 = np.zeros((n, n), np.uint8)
        cv2.line(m8, p0, p1, 255, 1, cv2.LINE_AA)
        b = m8 > 127
        img[b] = 0.1
        mask[b] = 0


def render(rng, size=256, oversample=2):
    """One image (size x size x 3 uint8, RGB) and its sky mask (size x size float in [0, 1])."""
    n = size * oversample
    R = n / 2 * rng.uniform(0.9, 1.0)
    yy, xx = np.mgrid[:n, :n].astype(np.float32)
    cx, cy = n / 2 + rng.normal(0, n * 0.005), n / 2 + rng.normal(0, n * 0.005)
    r = np.hypot(xx - cx, yy - cy)
    phi = np.arctan2(yy - cy, xx - cx)
    fov = np.radians(rng.uniform(170, 195))
    el = np.pi / 2 - (r / R) * fov / 2
    inside = r <= R
    sky = _sky(rng, n, el, phi)
    img = sky.copy()
    mask = np.ones((n, n), np.float32)
    _walls(rng, n, el, phi, sky, img, mask)
    mask[el < 0] = 0  # below the horizon: ground / street furniture
    ground = _hsv_colour(rng.uniform(0, 60), rng.uniform(0, 0.3), rng.uniform(0.2, 0.5))
    img[el < 0] = ground
    _trees(rng, n, r, phi, R, img, mask)
    _poles(rng, n, R, img, mask)
    img = img + _sun(rng, n, el, phi)[..., None] * rng.uniform(0.5, 1.0)
    # exposure, colour cast, vignetting
    img = img * rng.uniform(0.7, 1.4) * rng.uniform(0.9, 1.1, 3)
    img = img * (1 - rng.uniform(0, 0.5) * (r / R) ** 2)[..., None]
    img = np.clip(img, 0, 1) ** rng.uniform(0.7, 1.4)
    # the lens rim and the surround
    rim = (r > R * rng.uniform(0.96, 0.995)) & inside
    img[rim] = img[rim] * rng.uniform(0.1, 0.5)
    surround = 1.0 if rng.random() < 0.7 else 0.0
    img[~inside] = surround
    mask[~inside] = 0
    if rng.random() < 0.5:
        img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.3, 1.5))
    img = cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA)
    mask = cv2.resize(mask, (size, size), interpolation=cv2.INTER_AREA)
    img = img + rng.normal(0, rng.uniform(0, 0.03), img.shape).astype(np.float32)
    out = np.clip(img * 255 + 0.5, 0, 255).astype(np.uint8)
    if rng.random() < 0.5:
        q = int(rng.integers(40, 95))
        enc = cv2.imencode(".jpg", out[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, q])[1]
        out = cv2.imdecode(enc, cv2.IMREAD_COLOR)[:, :, ::-1]
    return np.ascontiguousarray(out), mask.astype(np.float32)


if __name__ == "__main__":
    import sys

    g = np.random.default_rng(0)
    tiles = []
    for i in range(8):
        im, m = render(g)
        tiles.append(np.hstack([im[:, :, ::-1], cv2.cvtColor((m * 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)]))
    cv2.imwrite(sys.argv[1] if len(sys.argv) > 1 else "/tmp/synth.png",
                np.vstack([np.hstack(tiles[:4]), np.hstack(tiles[4:])]))
