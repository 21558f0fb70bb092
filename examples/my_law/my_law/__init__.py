"""An example teleopnet control law kept outside the package (docs/adding-a-law.md)."""
