"""A float64 reference of the whole scoring pipeline: torch for the network and the
resizes (independent implementations), NumPy for everything else."""

import numpy as np
import torch
import torch.nn.functional as F

from tests.test_bezier import np_viability
from tests.test_prior import np_classify
from tests.torch_helpers import torch_twin


def _up(x, H, W, mode):
    """[h, w, ...] → [H, W, ...] with torch.interpolate (align_corners=False for bilinear)."""
    t = torch.tensor(np.moveaxis(x.reshape(*x.shape[:2], -1), -1, 0)[None], dtype=torch.float64)
    kw = dict(align_corners=False) if mode == "bilinear" else {}
    y = F.interpolate(t, size=(H, W), mode=mode, **kw)[0].numpy()
    return np.moveaxis(y, 0, -1).reshape(H, W, *x.shape[2:])


def reference_scores(bundle, cfg, feats, depth, held_feats, held_cats, K=None, pos=None, mask=None):
    """Frame values [b,t,m], validity, trajectory values [b,m] and risk images [b,t,m,H,W]."""
    net = torch_twin(bundle.model, torch.float64)
    cents = np.asarray(bundle.object_lut.centroids, np.float64)
    cent_cat = np.asarray(bundle.object_lut.category)
    p_safe = np.asarray(bundle.risk_lut.p_safe, np.float64)
    D = bundle.config.max_distance
    b, t, h, w, c = feats.shape
    H, W = depth.shape[2:]
    m = len(held_feats)
    unit = lambda x: x / np.linalg.norm(x, axis=-1, keepdims=True)  # noqa: E731
    values = np.zeros((b, t, m))
    valid_f = np.zeros((b, t, m), bool)
    risk_img = np.zeros((b, t, m, H, W))
    for i in range(b):
        for j in range(t):
            if cfg.resolution == "grid":
                cells = unit(feats[i, j].astype(np.float64)).reshape(-1, c)
            else:
                cells = unit(_up(feats[i, j].astype(np.float64), H, W, "bilinear")).reshape(-1, c)
            cat, _ = np_classify(
                cells,
                cents,
                cent_cat,
                cfg.prior.mode,
                cfg.prior.tau,
                cfg.prior.temperature,
                cfg.prior.top_k,
            )
            for k in range(m):
                with torch.no_grad():
                    held = torch.tensor(
                        np.broadcast_to(held_feats[k], cells.shape).copy(), dtype=torch.float64
                    )
                    ctrl = net(held, torch.tensor(cells)).numpy()
                hk = held_cats[k]
                hp = np.where((cat >= 0) & (hk >= 0), p_safe[max(hk, 0), np.maximum(cat, 0)], 0.5)
                if cfg.resolution == "grid":
                    ctrl = _up(ctrl.reshape(h, w, -1), H, W, "bilinear")
                    hp = _up(hp.reshape(h, w), H, W, "bilinear")
                else:
                    ctrl, hp = ctrl.reshape(H, W, -1), hp.reshape(H, W)
                z = depth[i, j].astype(np.float64)
                if cfg.distance == "euclidean":
                    fx, fy, cx, cy = K
                    v_, u_ = np.mgrid[0:H, 0:W]
                    p = np.stack([(u_ - cx) * z / fx, (v_ - cy) * z / fy, z], -1)
                    d = np.linalg.norm(p - pos[i, j, k], axis=-1)
                else:
                    d = z
                ok = np.isfinite(z) & (z > 0) & np.isfinite(d)
                if mask is not None:
                    ok &= mask[i, j]
                d = np.where(ok, d, 0.0)
                v = np_viability(ctrl, hp, d, D, cfg.modulation, cfg.lam)
                r = 1 - v
                risk_img[i, j, k] = np.where(ok, r, 1.0)
                valid_f[i, j, k] = ok.any()
                values[i, j, k] = np.quantile(r[ok], cfg.frame_stat.q) if ok.any() else 1.0
    traj = np.array(
        [
            [
                values[i, valid_f[i, :, k], k].mean() if valid_f[i, :, k].any() else 1.0
                for k in range(m)
            ]
            for i in range(b)
        ]
    )
    return values, valid_f, traj, risk_img
