"""Participants of a study: scripted Bayes-rational agents, live keyboard, key-log replay."""
