"""The built-in railway vehicle: C source of an FMI 2.0 Co-Simulation FMU and its build."""
