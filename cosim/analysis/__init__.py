"""Post-processing: acceleration statistics in Gal, spectra, the run report."""
