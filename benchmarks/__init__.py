"""Speed benchmarks of the project (run as scripts; not part of the test suite)."""
