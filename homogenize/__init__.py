"""homogenize package."""
