"""pih benchmarks (`python -m benchmarks` or `pih bench`); never run by the unit tests."""
