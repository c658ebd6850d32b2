"""Statistics, APA formatting and the human-study report."""
