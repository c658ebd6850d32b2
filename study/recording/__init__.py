"""The Rerun recording of a session (the only package that imports rerun)."""
