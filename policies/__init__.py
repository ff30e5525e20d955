"""Learning parts of hl-tasks: the visual predictive model and CVAE (``policies.predictive``), their
training and evaluation CLIs; planners, grasp CNN and behaviour cloning come with later issues.
"""
