"""fullfem package."""
