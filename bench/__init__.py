"""Speed measurements (``make bench``): printed and saved to results/bench.json, never asserted."""
