"""An example plug-in control law for the ACLD controller node (positive position feedback)."""
