"""Study sessions: the protocol, the dialogue, the runner and its executors, the query policies."""
