"""The system's node list and launch plan (plan), and its nodes as processes (processes)."""
