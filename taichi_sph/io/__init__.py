"""Writing outputs: video, statistics, states, JSON; every file stays valid if a run is cut short."""
