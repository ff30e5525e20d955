"""The registered policies (``policies.registry``): scripted, random and planning agents."""

from policies.agents import bc, gqcnn, planners, scripted, transporter  # noqa: F401
