"""Behaviour cloning of a low-level controller from converted oracle demonstrations (state, image and image-sequence models)."""
