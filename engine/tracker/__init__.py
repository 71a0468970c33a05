"""The optical CMM: frames it delivers, and the simulated C-Track (visibility, noise)."""
