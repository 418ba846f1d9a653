# No logger at all (metrics.json is still written).
{}
