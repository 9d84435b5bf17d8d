"""Evaluation metrics (``tracking``: success, E_mpjpe, E_mpkpe as DESIGN.md defines them)."""
