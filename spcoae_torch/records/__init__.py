"""Records of learning: ARIs (batched, weighted), predictive padding, NMS/LSR, pictures."""

from spcoae_torch.records.evaluation import learning_scores, padded_assignments
from spcoae_torch.records.metrics import batched_ari, lsr, nms, weighted_ari

__all__ = ["batched_ari", "learning_scores", "lsr", "nms", "padded_assignments", "weighted_ari"]
