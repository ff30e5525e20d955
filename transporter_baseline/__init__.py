"""Transporter-network baselines (Zeng et al. 2020; goal-conditioned, Seita et al. 2021).

Empty for now: the package exists so that the distribution installs it; the models come with
issue 7.
"""
