"""The paper's experiments as reproducible benchmarks that write JSON and plots."""
