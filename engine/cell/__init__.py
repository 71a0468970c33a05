"""Cell descriptions: the TOML files under robots/, loaded and validated."""
