"""One thin module per executable."""
