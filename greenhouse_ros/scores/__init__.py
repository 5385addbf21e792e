"""Scores stage: the paper's Table 5 metrics (SPEC §6), tables, JSON and figures."""

from greenhouse_ros.scores.metrics import score, Scores
from greenhouse_ros.scores.report import (markdown_table, read_scores_json, write_figures,
                                          write_scores_json)

__all__ = ['Scores', 'markdown_table', 'read_scores_json', 'score', 'write_figures',
           'write_scores_json']
