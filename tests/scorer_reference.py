"""A float64 reference of the whole scoring pipeline: torch for the network and the
resizes (independent implementations), NumPy for everything else."""

import numpy as np
import torch
import torch.nn.functional as F

from tests.helpers import np_classify, np_prior, np_viability
from tests.torch_helpers import torch_twin


def _up(x, H, W, mode):
    """[h, w, ...] → [H, W, ...] with torch.interpolate (bilinear: align_corners=False;
    ``nearest-exact``: the cell under the pixel centre)."""
    t = torch.tensor(np.moveaxis(x.reshape(*x.shape[:2], -1), -1, 0)[None], dtype=torch.float64)
    kw = dict(align_corners=False) if mode == "bilinear" else {}
    y = F.interpolate(t, size=(H, W), mode=mode, **kw)[0].numpy()
    return np.moveaxis(y, 0, -1).reshape(H, W, *x.shape[2:])


def reference_scores(bundle, cfg, feats, depth, held_feats, held_cats, K=None, pos=None, mask=None):
    """Frame values [b,t,m], validity, trajectory values [b,m], risk images [b,t,m,H,W],
    category images [b,t,H,W] and reason images [b,t,m,H,W] (as a dict)."""
    net = torch_twin(bundle.model, torch.float64)
    cents = np.asarray(bundle.object_lut.centroids, np.float64)
    cent_cat = np.asarray(bundle.object_lut.category)
    p_safe = np.asarray(bundle.risk_lut.p_safe, np.float64)
    reasons = np.asarray(bundle.risk_lut.reason)
    D = bundle.config.max_distance
    b, t, h, w, c = feats.shape
    H, W = depth.shape[2:]
    m = len(held_feats)
    p = cfg.prior
    unit = lambda x: x / np.linalg.norm(x, axis=-1, keepdims=True)  # noqa: E731
    out = dict(
        values=np.zeros((b, t, m)),
        valid=np.zeros((b, t, m), bool),
        risk=np.zeros((b, t, m, H, W)),
        category=np.zeros((b, t, H, W), int),
        reason=np.zeros((b, t, m, H, W), int),
    )
    grid = cfg.resolution == "grid"
    for i in range(b):
        for j in range(t):
            f64 = feats[i, j].astype(np.float64)
            cells = unit(f64 if grid else _up(f64, H, W, "bilinear")).reshape(-1, c)
            cat, near = np_classify(cells, cents, cent_cat, p.mode, p.tau, p.temperature, p.top_k)
            to_px = (lambda x: _up(x.reshape(h, w), H, W, "nearest-exact")) if grid else None
            shown = cat.reshape(h, w) if grid else cat.reshape(H, W)
            out["category"][i, j] = to_px(shown) if grid else shown
            for k in range(m):
                with torch.no_grad():
                    held = torch.tensor(
                        np.broadcast_to(held_feats[k], cells.shape).copy(), dtype=torch.float64
                    )
                    ctrl = net(held, torch.tensor(cells)).numpy()
                hk = held_cats[k]
                hp = np_prior(
                    cells, cents, cent_cat, p_safe, hk, p.mode, p.tau, p.temperature, p.top_k
                )
                why = np.where(
                    (near >= 0) & (hk >= 0), reasons[max(hk, 0), np.maximum(near, 0)], -3
                )
                if grid:
                    ctrl = _up(ctrl.reshape(h, w, -1), H, W, "bilinear")
                    hp = _up(hp.reshape(h, w), H, W, "bilinear")
                    out["reason"][i, j, k] = to_px(why.astype(np.float64))
                else:
                    ctrl, hp = ctrl.reshape(H, W, -1), hp.reshape(H, W)
                    out["reason"][i, j, k] = why.reshape(H, W)
                z = depth[i, j].astype(np.float64)
                if cfg.distance == "euclidean":
                    fx, fy, cx, cy = K
                    v_, u_ = np.mgrid[0:H, 0:W]
                    pts = np.stack([(u_ - cx) * z / fx, (v_ - cy) * z / fy, z], -1)
                    d = np.linalg.norm(pts - pos[i, j, k], axis=-1)
                else:
                    d = z
                ok = np.isfinite(z) & (z > 0) & np.isfinite(d)
                if mask is not None:
                    ok &= mask[i, j]
                d = np.where(ok, d, 0.0)
                r = 1 - np_viability(ctrl, hp, d, D, cfg.modulation, cfg.lam)
                out["risk"][i, j, k] = np.where(ok, r, 1.0)
                out["valid"][i, j, k] = ok.any()
                out["values"][i, j, k] = np.quantile(r[ok], cfg.frame_stat.q) if ok.any() else 1.0
    valid = out["valid"]
    out["traj"] = np.array(
        [
            [
                out["values"][i, valid[i, :, k], k].mean() if valid[i, :, k].any() else 1.0
                for k in range(m)
            ]
            for i in range(b)
        ]
    )
    return out


def reference_cells(bundle, held, cells, cfg):
    """Float64 (ctrl [N, m, n], prior [N, m], reason [N, m], category [N]) of unit cells."""
    net = torch_twin(bundle.model, torch.float64)
    cents = np.asarray(bundle.object_lut.centroids, np.float64)
    cats = np.asarray(bundle.object_lut.category)
    p_safe = np.asarray(bundle.risk_lut.p_safe, np.float64)
    reasons = np.asarray(bundle.risk_lut.reason)
    p = cfg.prior
    shown, near = np_classify(cells, cents, cats, p.mode, p.tau, p.temperature, p.top_k)
    ctrl, h, why = [], [], []
    feats, cats_ = np.asarray(held.features, np.float64), np.asarray(held.category)
    for feat, cat in zip(feats, cats_, strict=True):
        with torch.no_grad():
            pair = torch.tensor(np.broadcast_to(feat, cells.shape).copy())
            ctrl.append(net(pair, torch.tensor(cells)).numpy())
        h.append(np_prior(cells, cents, cats, p_safe, cat, p.mode, p.tau, p.temperature, p.top_k))
        why.append(
            np.where((near >= 0) & (cat >= 0), reasons[max(cat, 0), np.maximum(near, 0)], -3)
        )
    return np.stack(ctrl, 1), np.stack(h, 1), np.stack(why, 1), shown
