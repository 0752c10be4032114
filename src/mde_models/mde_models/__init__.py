"""Transition models of the model-precondition stack, and the shared world and skill vocabulary."""
