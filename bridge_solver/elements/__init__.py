"""Vectorised element functions returning stacks of element matrices."""
