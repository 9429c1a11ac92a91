"""Evaluation: the spectral-clustering judge, Table 1 transition trials, diversity, reports.

``evaluation`` consumes loaded skill sets and meta controllers; it never imports the trainers.
"""

from evaluation.diversity import diversity, transition_curve, wilson_interval
from evaluation.evaluate import evaluate, judge_records
from evaluation.judge import NO_SKILL, SpectralJudge, TransductiveJudge, make_judge
from evaluation.report import render, write_report
from evaluation.segments import ending_segment, segment_features, windows
from evaluation.transition import TrialConfig, run_trial_chunk

__all__ = [
    "NO_SKILL",
    "SpectralJudge",
    "TransductiveJudge",
    "TrialConfig",
    "diversity",
    "ending_segment",
    "evaluate",
    "judge_records",
    "make_judge",
    "render",
    "run_trial_chunk",
    "segment_features",
    "transition_curve",
    "wilson_interval",
    "windows",
    "write_report",
]
