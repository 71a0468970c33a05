"""The operator interface in the browser (viser): presents the engine's state, sends commands."""
