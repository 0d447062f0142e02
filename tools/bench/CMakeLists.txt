# Benchmarks (Google Benchmark) comparing canyon with RTKLIB in the same run.
