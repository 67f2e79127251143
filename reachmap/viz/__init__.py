"""Figures (matplotlib, no pyplot state): regions, problem types I-IV, plans and the study."""
