"""The registered policies (``policies.registry``): scripted, random and planning agents."""

from policies.agents import planners, scripted  # noqa: F401
