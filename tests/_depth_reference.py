"""An independent, plainly written re-implementation of monodepth2's depth evaluation
(evaluate_depth.py: compute_errors, Garg crop, median scaling, clipping), used as the
reference in tests. Written from the formulas, one image at a time, no shared code with
vlrc_eval.
"""
import numpy as np


def compute_errors(gt, pred):
    thresh = np.maximum((gt / pred), (pred / gt))
    a1 = (thresh < 1.25).mean()
    a2 = (thresh < 1.25 ** 2).mean()
    a3 = (thresh < 1.25 ** 3).mean()
    rmse = np.sqrt(((gt - pred) ** 2).mean())
    rmse_log = np.sqrt(((np.log(gt) - np.log(pred)) ** 2).mean())
    abs_rel = np.mean(np.abs(gt - pred) / gt)
    sq_rel = np.mean(((gt - pred) ** 2) / gt)
    log10 = np.mean(np.abs(np.log10(pred) - np.log10(gt)))
    d = np.log(pred) - np.log(gt)
    silog = np.sqrt(np.mean(d ** 2) - np.mean(d) ** 2)
    return dict(abs_rel=abs_rel, sq_rel=sq_rel, rmse=rmse, rmse_log=rmse_log, log10=log10,
                silog=silog, delta1=a1, delta2=a2, delta3=a3)


def crop_box(h, w, crop):
    if crop == "garg":
        return np.array([0.40810811 * h, 0.99189189 * h, 0.03594771 * w, 0.96405229 * w]).astype(np.int32)
    if crop == "eigen":
        return np.array([0.3324324 * h, 0.91351351 * h, 0.0359477 * w, 0.96405229 * w]).astype(np.int32)
    if crop == "nyu":
        return np.array([45, 471, 41, 601])
    return np.array([0, h, 0, w])


def evaluate_image(gt, pred, min_d, max_d, crop, align):
    """gt (H, W) metres; pred (H, W) depth already at GT size."""
    h, w = gt.shape
    mask = np.logical_and(gt > min_d, gt < max_d)
    box = crop_box(h, w, crop)
    crop_mask = np.zeros(mask.shape)
    crop_mask[box[0]:box[1], box[2]:box[3]] = 1
    mask = np.logical_and(mask, crop_mask)
    p = pred[mask]
    g = gt[mask]
    if align == "median":
        p = p * (np.median(g) / np.median(p))
    elif align == "scale":
        p = p * (np.sum(p * g) / np.sum(p * p))
    elif align == "scale-shift":
        A = np.stack([p, np.ones_like(p)], 1)
        s, t = np.linalg.lstsq(A, g, rcond=None)[0]
        p = p * s + t
    p = np.clip(p, min_d, max_d)
    return compute_errors(g, p), mask.sum()


def evaluate_video(gts, preds, min_d, max_d):
    """MonST3R / CUT3R style: one least-squares scale and shift per sequence, all pixels of
    the sequence pooled. Returns (metrics, valid_pixels)."""
    g_all, p_all = [], []
    for gt, pred in zip(gts, preds):
        mask = np.logical_and(gt > min_d, gt < max_d)
        g_all.append(gt[mask])
        p_all.append(pred[mask])
    g = np.concatenate(g_all)
    p = np.concatenate(p_all)
    A = np.stack([p, np.ones_like(p)], 1)
    s, t = np.linalg.lstsq(A, g, rcond=None)[0]
    p = np.clip(p * s + t, min_d, max_d)
    return compute_errors(g, p), g.size
