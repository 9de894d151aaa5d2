"""Layer 6, studies: the paper's reproduction, its report, benchmarks, selection studies."""
