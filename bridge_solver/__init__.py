"""Finite-element bridge models, eigen analysis and HHT-alpha time stepping."""
