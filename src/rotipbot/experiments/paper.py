"""The paper's numbers (RoTipBot, IEEE T-RO 2025) that the benches are measured against, in one
place: each table and figure by its number."""

from __future__ import annotations

# Sec. V-B-1: mean error (deg) of the stack's normal from each modality
PAPER_MEAN_ERROR_DEG = {"tactile": 1.51, "vision": 7.82, "force": 11.14}
# Fig. 7: peak squeeze force (N) by where the tips press the stack
PAPER_MAX_FORCE_N = {"centre": 1.246, "edge": 0.753, "corner_edge": 0.731, "corner": 0.419}
# Table V: sheet edge detection
PAPER_TABLE_V = {
    "printer": {"recall": 0.919, "ap50": 0.945, "ap50_95": 0.553},
    "coated": {"recall": 0.878, "ap50": 0.941, "ap50_95": 0.497},
    "plastic": {"recall": 0.954, "ap50": 0.981, "ap50_95": 0.573},
}
# Sec. V-C-2: tactile counting accuracy, at the paper's feeding speed
PAPER_COUNTING = {"printer": 0.97, "coated": 0.94, "plastic": 0.98}
PAPER_SPEED_DEG_S = 90.0
# Table VII (Appendix A)
PAPER_TABLE_VII = "DeepLabV3+ on an RTX-3090: best 96.92 % mIoU (ResNet-50 @ 256) at 174 Hz"
# Table II: (one-finger SR, two-finger SR) by method
PAPER_TABLE_II = {
    "vision": (0.5, 0.3),
    "vision+force (WA)": (1.0, 0.5),
    "vision+force": (1.0, 0.55),
    "vision+force+tactile": (1.0, 1.0),
}
# Table IV, (SR, PPM) by approach, stand angle and material; FlipBot and Flex&Flip as the
# paper copies them from the FlipBot paper
_T4 = {
    "Flex&Flip (reported)": {
        60: ((0.60, 3.10), (0.57, 2.95), (0.43, 2.59)),
        30: ((0.69, 3.57), (0.73, 3.77), (0.43, 2.22)),
        0: ((0.71, 3.65), (0.80, 4.11), (0.51, 2.61)),
    },
    "FlipBot (reported)": {
        60: ((0.83, 4.28), (0.81, 4.18), (0.68, 3.52)),
        30: ((0.91, 4.68), (0.91, 4.70), (0.67, 3.46)),
        0: ((0.92, 4.75), (0.95, 4.91), (0.75, 3.88)),
    },
    "RoTipBot (w/o counting)": {
        60: ((0.90, 12.3), (0.87, 10.9), (0.94, 11.3)),
        30: ((0.92, 11.7), (0.89, 11.2), (0.93, 11.5)),
        0: ((0.92, 12.1), (0.90, 11.5), (0.94, 11.8)),
    },
    "RoTipBot": {
        60: ((0.95, 11.0), (0.91, 9.9), (0.97, 10.9)),
        30: ((0.95, 10.5), (0.92, 10.7), (0.98, 10.4)),
        0: ((0.96, 11.2), (0.93, 10.2), (0.97, 10.7)),
    },
}
PAPER_TABLE_IV = {
    m: {
        str(t): {mat: {"sr": v[0], "ppm": v[1]} for mat, v in zip(("printer", "coated", "plastic"), row)}
        for t, row in d.items()
    }
    for m, d in _T4.items()
}
PAPER_TABLE_III = {
    "w/o CA": {"1-3": "1.14 +- 0.30", "4-6": "1.78 +- 0.80", "7-9": "N/A", "10-12": "N/A"},
    "w/ CA": {"1-3": "0.98 +- 0.15", "4-6": "0.83 +- 0.13", "7-9": "0.93 +- 0.12", "10-12": "0.84 +- 0.13"},
}
PAPER_TABLE_VI = {
    "RoTipBot": 0.949,
    "TAS (no CA)": 0.637,
    "S (no TA, no CA)": 0.282,
    "rigid tips": 0.0,
}  # TacRot-like: not in the paper


GRASP_REFERENCE = {
    "RoTipBot": "RoTipBot",
    "RoTipBot (w/o counting)": "RoTipBot (w/o counting)",
    "single sheet per closure": "FlipBot (reported)",
}
