"""Dynamic pose correction engine (headless)."""
