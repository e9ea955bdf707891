"""Association accuracy of the MOT head against the GT association (validation before online eval).

For one frame: ``log_plan`` [M+1, N+1] (dustbin row/column last), valid tracklets ``trk_mask`` [M],
valid proposals ``det_mask`` [N], GT association ``trk_id[i] == det_gt_inst[j]`` (docs/KEYS.md).
Each valid tracklet row picks its argmax column among valid proposals + dustbin; each valid proposal
column picks its argmax row among valid tracklets + dustbin. The accuracy is the share of those
choices that equal the GT (a match, or the dustbin for deaths / births / false positives).
"""

from __future__ import annotations

import torch


def association_counts(log_plan: torch.Tensor, trk_mask: torch.Tensor, det_mask: torch.Tensor,
                       trk_id: torch.Tensor, det_gt_inst: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(correct, total) over a batch of frames; shapes [..., M+1, N+1], [..., M], [..., N]."""
    M, N = trk_mask.shape[-1], det_mask.shape[-1]
    plan = log_plan.float()
    gt = (trk_id[..., :, None] == det_gt_inst[..., None, :]) & trk_mask[..., :, None] & det_mask[..., None, :]
    gt = gt & (det_gt_inst[..., None, :] >= 0)
    neg = torch.finfo(plan.dtype).min
    # rows: tracklet i -> proposal j or dustbin N
    col_ok = torch.cat([det_mask, torch.ones_like(det_mask[..., :1])], dim=-1)
    rows = plan[..., :M, :].masked_fill(~col_ok[..., None, :], neg)
    pred_row = rows.argmax(dim=-1)
    has = gt.any(dim=-1)
    gt_row = torch.where(has, gt.float().argmax(dim=-1), torch.full_like(pred_row, N))
    row_ok = (pred_row == gt_row) & trk_mask
    # columns: proposal j -> tracklet i or dustbin M
    row_valid = torch.cat([trk_mask, torch.ones_like(trk_mask[..., :1])], dim=-1)
    cols = plan[..., :, :N].masked_fill(~row_valid[..., :, None], neg)
    pred_col = cols.argmax(dim=-2)
    has_c = gt.any(dim=-2)
    gt_col = torch.where(has_c, gt.float().argmax(dim=-2), torch.full_like(pred_col, M))
    col_ok_ = (pred_col == gt_col) & det_mask
    correct = row_ok.sum() + col_ok_.sum()
    total = trk_mask.sum() + det_mask.sum()
    return correct, total
