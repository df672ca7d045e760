"""Bridge models: built-in beams, the rails and (elsewhere in this package) the viaducts."""
