"""Transporter-network baselines (Zeng et al. 2020; goal-conditioned "goal-split", Seita et al. 2021).

``networks`` (stride-1 FCNs, rotated attention, FFT transport), ``model`` (losses, argmax actions,
yaw conventions), ``data`` (heightmaps of demos, SE(2) augmentation), ``train`` (the CLI) and
``checkpoint`` (shipped names ``transporter`` and ``transporter_goal``). See docs/transporter.md.
"""
