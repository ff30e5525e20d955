"""Planners over learned predictive models: CEM over pick-and-places, and low-level visual MPC."""
