"""The test protocol: held-out start/goal pairs, episodes, figures with intervals
(`protocol`), shortest paths on a free-space grid (`geodesic`), the statistics of
comparisons (`stats`), and the reference policies that need no training (`baselines`)."""
