"""Analyses on the closed loop (sim layer 8.1): the hover setup and linearization they
share (``analysis``), step responses (``step``), loop margins (``margins``),
loop shaping (``loopshape``) and Ziegler–Nichols tuning (``tuning``). They import only
the loop below them (docs/architecture.md, "Inside sim").
"""
