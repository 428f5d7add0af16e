"""The demo (``make demo``): its session, its touch trials and its report."""
